//! The sensor head of a hardware backend: the serial frames of [`crate::protocol::head_frame`]
//! read from a serial port (`serialport`) or, for the emulator, a local TCP socket; the decoder
//! resynchronises after garbage. Two safety rules stop the run: no fresh frame within
//! `stale_after_s` (the head or its cable failed), and any valid reading below
//! `hard_clearance_m` (emergency stop, whatever the agents would do).

use nalgebra::Isometry3;
use serde::{Deserialize, Serialize};
use std::io::Read;
use std::time::{Duration, Instant};

use super::BackendError;
use crate::config::FieldError;
use crate::protocol::head_frame::{FrameDecoder, RawReading};
use crate::sim::tof::{Reading, SensorHead, SensorHeadConfig};

/// Where a hardware backend's head readings come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HeadLinkKind {
    /// The simulated head on the measured arm pose (virtual obstacles only).
    #[default]
    Simulated,
    /// The real head's frames over a serial port (or `tcp://host:port` for the emulator).
    Serial,
}

/// `[backend.head]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HeadLinkConfig {
    /// Source of the readings.
    pub kind: HeadLinkKind,
    /// Serial device (e.g. `/dev/ttyUSB0`), or `tcp://host:port` (`harness emulate head`).
    pub port: String,
    /// Baud rate of the serial port (ignored on TCP).
    pub baud: u32,
    /// No new frame within this time stops the run (s). Default 0.2 (three 15 Hz frames).
    pub stale_after_s: f64,
    /// A valid reading below this stops the run at once (m). Default 0.05 (the VL53L1X reports
    /// nothing reliable below 0.04 m, so a smaller value would never trigger).
    pub hard_clearance_m: f64,
}

impl Default for HeadLinkConfig {
    fn default() -> Self {
        Self {
            kind: HeadLinkKind::Simulated,
            port: String::new(),
            baud: 115_200,
            stale_after_s: 0.2,
            hard_clearance_m: 0.05,
        }
    }
}

impl HeadLinkConfig {
    /// Checks the values; the error names the field.
    pub fn validate(&self) -> Result<(), FieldError> {
        if !(self.stale_after_s > 0.0 && self.stale_after_s.is_finite()) {
            return Err(FieldError::new(
                "backend.head.stale_after_s",
                "a positive finite time (s)",
                self.stale_after_s,
            ));
        }
        if !(self.hard_clearance_m >= 0.0 && self.hard_clearance_m.is_finite()) {
            return Err(FieldError::new(
                "backend.head.hard_clearance_m",
                "a finite distance ≥ 0 (m)",
                self.hard_clearance_m,
            ));
        }
        if self.kind == HeadLinkKind::Serial && self.port.is_empty() {
            return Err(FieldError::new(
                "backend.head.port",
                "a serial device (/dev/ttyUSB0) or tcp://host:port",
                "\"\"",
            ));
        }
        Ok(())
    }
}

trait ByteSource: Send {
    /// Appends whatever bytes have arrived, without blocking.
    fn read_available(&mut self, out: &mut Vec<u8>) -> std::io::Result<()>;
}

struct SerialSource(Box<dyn serialport::SerialPort>);

impl ByteSource for SerialSource {
    fn read_available(&mut self, out: &mut Vec<u8>) -> std::io::Result<()> {
        let n = self.0.bytes_to_read().map_err(std::io::Error::other)? as usize;
        if n > 0 {
            let start = out.len();
            out.resize(start + n, 0);
            let got = self.0.read(&mut out[start..])?;
            out.truncate(start + got);
        }
        Ok(())
    }
}

struct TcpSource(std::net::TcpStream);

impl ByteSource for TcpSource {
    fn read_available(&mut self, out: &mut Vec<u8>) -> std::io::Result<()> {
        let mut buf = [0u8; 4096];
        loop {
            match self.0.read(&mut buf) {
                Ok(0) => return Err(std::io::ErrorKind::UnexpectedEof.into()),
                Ok(n) => out.extend_from_slice(&buf[..n]),
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => return Ok(()),
                Err(e) => return Err(e),
            }
        }
    }
}

/// A live head: the byte source, the decoder and the latest frame.
pub struct HeadLink {
    cfg: HeadLinkConfig,
    source: Box<dyn ByteSource>,
    decoder: FrameDecoder,
    geometry: SensorHead,
    latest: Option<Vec<RawReading>>,
    fresh_at: Instant,
    buf: Vec<u8>,
}

const NAME: &str = "sensor head";

impl HeadLink {
    /// Opens the port named by `cfg` for a head laid out as `head` (mounts, range cap).
    pub fn new(cfg: &HeadLinkConfig, head: &SensorHeadConfig) -> Result<Self, FieldError> {
        cfg.validate()?;
        let geometry = SensorHead::new(head.clone(), 0)?;
        let source: Box<dyn ByteSource> = if let Some(addr) = cfg.port.strip_prefix("tcp://") {
            let s = std::net::TcpStream::connect(addr)
                .and_then(|s| s.set_nonblocking(true).map(|()| s))
                .map_err(|e| {
                    FieldError::new(
                        "backend.head.port",
                        "a reachable head stream",
                        format!("{addr}: {e}"),
                    )
                })?;
            Box::new(TcpSource(s))
        } else {
            let p = serialport::new(&cfg.port, cfg.baud)
                .timeout(Duration::from_millis(1))
                .open()
                .map_err(|e| {
                    FieldError::new(
                        "backend.head.port",
                        "a serial device that opens",
                        format!("{}: {e}", cfg.port),
                    )
                })?;
            Box::new(SerialSource(p))
        };
        Ok(Self {
            cfg: cfg.clone(),
            source,
            decoder: FrameDecoder::expecting(geometry.count()),
            geometry,
            latest: None,
            fresh_at: Instant::now(),
            buf: Vec::new(),
        })
    }

    /// Reads what has arrived; a fault when no frame has been fresh for `stale_after_s`.
    pub fn poll(&mut self) -> Result<(), BackendError> {
        self.buf.clear();
        if let Err(e) = self.source.read_available(&mut self.buf) {
            return Err(BackendError::fault(
                NAME,
                format!("reading {}: {e}", self.cfg.port),
            ));
        }
        if let Some(f) = self.decoder.push(&self.buf).pop() {
            self.latest = Some(f.readings);
            self.fresh_at = Instant::now();
        }
        let age = self.fresh_at.elapsed().as_secs_f64();
        if age > self.cfg.stale_after_s {
            return Err(BackendError::fault(
                NAME,
                format!(
                    "stale: no valid frame for {:.0} ms (limit backend.head.stale_after_s = {} s; \
                     {} frames rejected so far)",
                    age * 1e3,
                    self.cfg.stale_after_s,
                    self.decoder.stats().rejected()
                ),
            ));
        }
        Ok(())
    }

    /// The decoder's counters (frames, rejected headers and CRCs, skipped bytes, lost frames).
    pub fn stats(&self) -> crate::protocol::head_frame::DecodeStats {
        self.decoder.stats()
    }

    /// Emergency stop: a fault when any valid reading is below `hard_clearance_m`.
    pub fn check_clearance(&self) -> Result<(), BackendError> {
        for (i, r) in self.latest.iter().flatten().enumerate() {
            let d = f64::from(r.range_mm) * 1e-3;
            if r.status == 0 && d < self.cfg.hard_clearance_m {
                return Err(BackendError::fault(
                    NAME,
                    format!(
                        "emergency stop: sensor {i} reads {:.0} mm, below the hard clearance \
                         backend.head.hard_clearance_m = {:.0} mm",
                        d * 1e3,
                        self.cfg.hard_clearance_m * 1e3
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The latest readings with the geometry of the arm pose `tcp`.
    pub fn readings(&self, tcp: &Isometry3<f64>) -> Vec<Reading> {
        self.latest
            .iter()
            .flatten()
            .enumerate()
            .map(|(i, r)| {
                let (o, d) = self.geometry.sensor_pose(i, tcp);
                Reading {
                    range_m: f64::from(r.range_mm) * 1e-3,
                    status: r.status,
                    origin_m: o.coords.into(),
                    direction: d.into(),
                }
            })
            .collect()
    }

    /// The head's `d_obs` at `tcp` (as [`SensorHead::nearest`]).
    pub fn nearest(&self, tcp: &Isometry3<f64>) -> Option<(f64, [f64; 3])> {
        let max = self.geometry.config().max_range_m;
        self.readings(tcp)
            .into_iter()
            .filter(|r| r.usable(max))
            .min_by(|a, b| a.range_m.total_cmp(&b.range_m))
            .map(|r| (r.range_m, r.direction.map(|d| d * r.range_m)))
    }
}
