//! Emulators of the hardware on the other side of the hardware backends, for tests and demos
//! over loopback: the MELFA controller ([`melfa`]) and the wrist sensor head ([`head`]).

pub mod driver;
pub mod head;
pub mod melfa;
