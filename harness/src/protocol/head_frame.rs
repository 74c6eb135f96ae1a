//! The serial frame of the wrist sensor head: what the head's microcontroller sends over UART
//! once per sampling period, one reading per time-of-flight sensor. The simulated head encodes
//! every sample with [`encode`] and reads it back through [`FrameDecoder`], so the simulator and
//! the hardware backend take the same path from bytes to readings.
//!
//! Layout (little-endian), for `n` sensors (1 ≤ n ≤ [`MAX_SENSORS`]), `10 + 3n + 2` bytes:
//!
//! | offset | size | field |
//! |---|---|---|
//! | 0 | 2 | sync `0xA5 0x5A` |
//! | 2 | 1 | format version, [`VERSION`] |
//! | 3 | 1 | sensor count `n` |
//! | 4 | 2 | sequence number (u16, wraps) |
//! | 6 | 4 | head timestamp (u32, µs since head start, wraps) |
//! | 10 | 3n | per sensor: range (u16, mm) then range status (u8, VL53L1X ULD codes) |
//! | 10 + 3n | 2 | CRC-16/CCITT-FALSE of bytes 2 .. 10 + 3n |
//!
//! The CRC is the 12-line bitwise CRC-16 written here on purpose (no crate for 12 lines).

/// First and second sync byte.
pub const SYNC: [u8; 2] = [0xA5, 0x5A];
/// Frame format version.
pub const VERSION: u8 = 1;
/// Most sensors a frame may carry.
pub const MAX_SENSORS: usize = 32;
/// Bytes before the readings.
pub const HEADER_LEN: usize = 10;

/// One sensor's reading as the chip reports it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RawReading {
    /// Range (mm); `8192 − status` when there is no target.
    pub range_mm: u16,
    /// Range status (0 valid, 2 signal fail / no target, 4 out of bounds, …).
    pub status: u8,
}

/// A decoded frame.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct HeadFrame {
    /// Sequence number (wraps at 2¹⁶).
    pub seq: u16,
    /// Head timestamp (µs, wraps at 2³²).
    pub time_us: u32,
    /// One reading per sensor, in sensor order.
    pub readings: Vec<RawReading>,
}

/// Length in bytes of a frame with `n` sensors.
pub fn frame_len(n: usize) -> usize {
    HEADER_LEN + 3 * n + 2
}

/// CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final xor).
pub fn crc16(bytes: &[u8]) -> u16 {
    let mut crc: u16 = 0xFFFF;
    for &b in bytes {
        crc ^= u16::from(b) << 8;
        for _ in 0..8 {
            crc = if crc & 0x8000 != 0 {
                (crc << 1) ^ 0x1021
            } else {
                crc << 1
            };
        }
    }
    crc
}

/// Why a frame cannot be encoded.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("a head frame carries 1 to {MAX_SENSORS} readings, found {0}")]
pub struct EncodeError(pub usize);

/// Appends the bytes of `frame` to `out`.
pub fn encode(frame: &HeadFrame, out: &mut Vec<u8>) -> Result<(), EncodeError> {
    let n = frame.readings.len();
    if n == 0 || n > MAX_SENSORS {
        return Err(EncodeError(n));
    }
    let start = out.len();
    out.extend_from_slice(&SYNC);
    out.push(VERSION);
    out.push(n as u8);
    out.extend_from_slice(&frame.seq.to_le_bytes());
    out.extend_from_slice(&frame.time_us.to_le_bytes());
    for r in &frame.readings {
        out.extend_from_slice(&r.range_mm.to_le_bytes());
        out.push(r.status);
    }
    let crc = crc16(&out[start + 2..]);
    out.extend_from_slice(&crc.to_le_bytes());
    Ok(())
}

/// What the decoder has seen so far.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DecodeStats {
    /// Frames accepted.
    pub frames: u64,
    /// Candidate frames rejected for a wrong checksum.
    pub crc_errors: u64,
    /// Candidate frames rejected for an unknown version or an impossible sensor count.
    pub bad_headers: u64,
    /// Bytes discarded while searching for a sync pattern.
    pub skipped_bytes: u64,
    /// Frames missing between accepted ones, from sequence-number gaps.
    pub lost_frames: u64,
}

impl DecodeStats {
    /// Rejected candidate frames (checksum or header).
    pub fn rejected(&self) -> u64 {
        self.crc_errors + self.bad_headers
    }
}

/// A streaming decoder: feed it bytes as they arrive, in chunks of any size; it resynchronises
/// after garbage, rejects and counts corrupted frames, and never panics.
#[derive(Debug, Clone, Default)]
pub struct FrameDecoder {
    buf: Vec<u8>,
    stats: DecodeStats,
    last_seq: Option<u16>,
    expected_sensors: Option<usize>,
}

impl FrameDecoder {
    /// A decoder accepting any sensor count.
    pub fn new() -> Self {
        Self::default()
    }

    /// A decoder that rejects frames whose sensor count is not `n` (counted as bad headers).
    pub fn expecting(n: usize) -> Self {
        Self {
            expected_sensors: Some(n),
            ..Self::default()
        }
    }

    /// Counters so far.
    pub fn stats(&self) -> DecodeStats {
        self.stats
    }

    /// Feeds `bytes` and returns the frames completed by them, oldest first.
    pub fn push(&mut self, bytes: &[u8]) -> Vec<HeadFrame> {
        self.buf.extend_from_slice(bytes);
        let mut frames = Vec::new();
        let mut pos = 0;
        loop {
            // Find the next sync pattern at or after `pos`.
            let Some(off) = self.buf[pos..].windows(2).position(|w| w == SYNC) else {
                // Keep a trailing first sync byte: its partner may arrive with the next chunk.
                let keep = usize::from(self.buf.last() == Some(&SYNC[0]) && self.buf.len() > pos);
                let drop = self.buf.len() - pos - keep;
                self.stats.skipped_bytes += drop as u64;
                pos = self.buf.len() - keep;
                break;
            };
            self.stats.skipped_bytes += off as u64;
            pos += off;
            let rest = &self.buf[pos..];
            if rest.len() < 4 {
                break;
            }
            let n = usize::from(rest[3]);
            let header_ok = rest[2] == VERSION
                && (1..=MAX_SENSORS).contains(&n)
                && self.expected_sensors.is_none_or(|e| e == n);
            if !header_ok {
                self.stats.bad_headers += 1;
                pos += 1;
                continue;
            }
            let len = frame_len(n);
            if rest.len() < len {
                break;
            }
            let body = &rest[2..len - 2];
            let crc = u16::from_le_bytes([rest[len - 2], rest[len - 1]]);
            if crc16(body) != crc {
                self.stats.crc_errors += 1;
                pos += 1;
                continue;
            }
            let seq = u16::from_le_bytes([rest[4], rest[5]]);
            let time_us = u32::from_le_bytes([rest[6], rest[7], rest[8], rest[9]]);
            let readings = rest[HEADER_LEN..len - 2]
                .chunks_exact(3)
                .map(|c| RawReading {
                    range_mm: u16::from_le_bytes([c[0], c[1]]),
                    status: c[2],
                })
                .collect();
            if let Some(last) = self.last_seq {
                self.stats.lost_frames += u64::from(seq.wrapping_sub(last).wrapping_sub(1));
            }
            self.last_seq = Some(seq);
            self.stats.frames += 1;
            frames.push(HeadFrame {
                seq,
                time_us,
                readings,
            });
            pos += len;
        }
        self.buf.drain(..pos);
        frames
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc_matches_the_published_check_value() {
        // CRC-16/CCITT-FALSE of "123456789" is 0x29B1 (the catalogue's check value).
        assert_eq!(crc16(b"123456789"), 0x29B1);
    }

    #[test]
    fn byte_layout_matches_the_table() {
        let f = HeadFrame {
            seq: 0x0102,
            time_us: 0x0A0B0C0D,
            readings: vec![RawReading {
                range_mm: 0x1234,
                status: 4,
            }],
        };
        let mut b = Vec::new();
        encode(&f, &mut b).unwrap();
        assert_eq!(b.len(), frame_len(1));
        assert_eq!(
            &b[..10],
            &[0xA5, 0x5A, 1, 1, 0x02, 0x01, 0x0D, 0x0C, 0x0B, 0x0A]
        );
        assert_eq!(&b[10..13], &[0x34, 0x12, 4]);
        assert_eq!(u16::from_le_bytes([b[13], b[14]]), crc16(&b[2..13]));
    }
}
