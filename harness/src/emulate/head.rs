//! The sensor head's side of the serial link, for tests and demos (`harness emulate head`):
//! frames computed by the simulated head from a simulated scene, encoded as the real head's
//! serial frames and written to a pseudo-terminal or a TCP socket at the head's rate. Faults:
//! stop after a number of frames (the host must call the head stale), garbage bytes between
//! frames (the host must resynchronise).

use nalgebra::Isometry3;
use std::io::Write;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use crate::protocol::head_frame::{self, HeadFrame};
use crate::sim::obstacle::Scene;
use crate::sim::tof::SensorHead;

/// What to stream.
pub struct HeadStream {
    /// The simulated head (its configuration and noise).
    pub head: SensorHead,
    /// The scene it looks at (all obstacles present).
    pub scene: Scene,
    /// Where the head is: the TCP pose (m, base frame).
    pub tcp: Isometry3<f64>,
    /// Frames per second.
    pub rate_hz: f64,
    /// Stop sending after this many frames (0: never).
    pub max_frames: u64,
    /// Write 7 garbage bytes before every n-th frame (0: never).
    pub garbage_every: u64,
}

impl HeadStream {
    /// Writes frames to `sink` until `stop` is set, the sink fails, or `max_frames` were sent;
    /// returns the number of frames written.
    pub fn run(&mut self, sink: &mut dyn Write, stop: &AtomicBool) -> u64 {
        let period = Duration::from_secs_f64(1.0 / self.rate_hz);
        let t0 = Instant::now();
        let mut seq: u16 = 0;
        let mut sent = 0u64;
        let mut bytes = Vec::new();
        while !stop.load(Ordering::SeqCst) {
            if self.max_frames > 0 && sent >= self.max_frames {
                // Silent but alive: the host must notice the missing frames itself.
                std::thread::sleep(Duration::from_millis(10));
                continue;
            }
            let readings = self.head.measure(&self.tcp, &self.scene);
            let frame = HeadFrame {
                seq,
                time_us: (t0.elapsed().as_micros() & 0xFFFF_FFFF) as u32,
                readings,
            };
            bytes.clear();
            if self.garbage_every > 0 && (sent + 1) % self.garbage_every == 0 {
                bytes.extend_from_slice(&[0xA5, 0x00, 0x5A, 0xFF, 0x13, 0xA5, 0x5A]);
            }
            if head_frame::encode(&frame, &mut bytes).is_err() {
                return sent;
            }
            if sink.write_all(&bytes).and_then(|()| sink.flush()).is_err() {
                return sent;
            }
            sent += 1;
            seq = seq.wrapping_add(1);
            std::thread::sleep(period);
        }
        sent
    }
}
