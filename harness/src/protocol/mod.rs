//! Wire formats shared by the simulator and the hardware backends: the sensor head's serial
//! frame, the MELFA packet, the JSON lines of external processes and the pipe they travel
//! over. They know nothing of environments, runs or reports.

pub mod head_frame;
pub mod mxt;
pub mod pipe;
pub mod plugin;
pub mod policy;
