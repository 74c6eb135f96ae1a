//! Emulators of the hardware on the other side of the hardware backends, for tests and demos
//! over loopback: the MELFA controller ([`melfa`]), the wrist sensor head ([`head`]) and the
//! plugin protocol's reference driver ([`driver`]); [`serve`] sets them up from a scenario.

pub mod driver;
pub mod head;
pub mod melfa;
pub mod serve;
