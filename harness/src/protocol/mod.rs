//! Wire formats shared by the simulator and the hardware backends: the sensor head's serial
//! frame. They know nothing of environments, runs or reports.

pub mod head_frame;
pub mod mxt;
pub mod plugin;
