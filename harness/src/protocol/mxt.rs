//! The Mitsubishi MELFA real-time external control packet (`MXTCMD`): one 196-byte UDP datagram
//! per controller cycle in each direction. Little-endian, IEEE-754 float32, natural alignment
//! (the reference notes, `robot-sensor-protocol.md` §2.2):
//!
//! | offset | size | field |
//! |---|---|---|
//! | 0 | 2 | `Command` (u16): 0 NULL, 1 MOVE, 255 END |
//! | 2 | 2 | `SendType` (u16): type of `dat` (0 none, 1 POSE, 2 JOINT, 3 PULSE) |
//! | 4 | 2 | `RecvType` (u16): monitor type wanted in (or returned in) `dat` |
//! | 6 | 2 | reserve |
//! | 8 | 40 | `dat` (POSE: x, y, z mm, a, b, c rad, l1, l2, u32 sflg1, sflg2; JOINT: j1…j8 rad; PULSE: i32 × 8) |
//! | 48 | 2 | `SendIOType` |
//! | 50 | 2 | `RecvIOType` |
//! | 52 | 2 | `BitTop` |
//! | 54 | 2 | `BitMask` |
//! | 56 | 2 | `IoData` |
//! | 58 | 2 | `TCount` (reply: missed-communication count) |
//! | 60 | 4 | `CCount` (PC: own counter; reply: controller counter) |
//! | 64, 108, 152 | 2 | `RecvType1/2/3` |
//! | 66, 110, 154 | 2 | reserve1/2/3 |
//! | 68, 112, 156 | 40 | `dat1/2/3` |
//!
//! The union `dat` is kept as its 40 raw bytes ([`Dat`]) with typed views, so a field never
//! changes its meaning by being decoded and re-encoded.

/// Size of every packet (bytes).
pub const PACKET_LEN: usize = 196;

/// `Command`: no motion (the first packet, and cycles without a new target).
pub const CMD_NULL: u16 = 0;
/// `Command`: move to the target in `dat`.
pub const CMD_MOVE: u16 = 1;
/// `Command`: end real-time control (`Mxt` returns on the controller).
pub const CMD_END: u16 = 255;

/// Data and monitor types (`SendType`, `RecvType*`).
pub mod data_type {
    /// No data.
    pub const NULL: u16 = 0;
    /// Command pose (x, y, z mm; a, b, c rad).
    pub const POSE: u16 = 1;
    /// Command joints (rad).
    pub const JOINT: u16 = 2;
    /// Command motor pulses.
    pub const PULSE: u16 = 3;
    /// Pose after the Mxt filter.
    pub const FPOSE: u16 = 4;
    /// Joints after the Mxt filter.
    pub const FJOINT: u16 = 5;
    /// Pulses after the Mxt filter.
    pub const FPULSE: u16 = 6;
    /// Encoder feedback pose.
    pub const FB_POSE: u16 = 7;
    /// Encoder feedback joints.
    pub const FB_JOINT: u16 = 8;
    /// Encoder feedback pulses.
    pub const FB_PULSE: u16 = 9;
    /// Current command (%), i32 layout.
    pub const CMDCUR: u16 = 10;
    /// Current feedback (%), i32 layout.
    pub const FBKCUR: u16 = 11;
    /// Largest type number.
    pub const MAX: u16 = 11;
    /// Whether `t` carries joints (rad).
    pub fn is_joint(t: u16) -> bool {
        matches!(t, JOINT | FJOINT | FB_JOINT)
    }
    /// Whether `t` carries a pose (mm, rad).
    pub fn is_pose(t: u16) -> bool {
        matches!(t, POSE | FPOSE | FB_POSE)
    }
}

/// Byte offsets of the fields (see the module table); the tests check each against the notes.
pub mod offset {
    /// `Command`.
    pub const COMMAND: usize = 0;
    /// `SendType`.
    pub const SEND_TYPE: usize = 2;
    /// `RecvType`.
    pub const RECV_TYPE: usize = 4;
    /// `dat`.
    pub const DAT: usize = 8;
    /// `SendIOType`.
    pub const SEND_IO_TYPE: usize = 48;
    /// `RecvIOType`.
    pub const RECV_IO_TYPE: usize = 50;
    /// `BitTop`.
    pub const BIT_TOP: usize = 52;
    /// `BitMask`.
    pub const BIT_MASK: usize = 54;
    /// `IoData`.
    pub const IO_DATA: usize = 56;
    /// `TCount`.
    pub const TCOUNT: usize = 58;
    /// `CCount`.
    pub const CCOUNT: usize = 60;
    /// `RecvType1`, `RecvType2`, `RecvType3`.
    pub const RECV_TYPE_N: [usize; 3] = [64, 108, 152];
    /// `dat1`, `dat2`, `dat3`.
    pub const DAT_N: [usize; 3] = [68, 112, 156];
}

/// The 40-byte `dat` union, raw.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Dat(pub [u8; 40]);

impl Default for Dat {
    fn default() -> Self {
        Self([0; 40])
    }
}

/// The POSE view of [`Dat`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pose {
    /// x, y, z (mm) and a, b, c (rad).
    pub xyzabc: [f32; 6],
    /// Additional axes l1, l2.
    pub l: [f32; 2],
    /// Structure flags (passed through, meaning not interpreted).
    pub sflg: [u32; 2],
}

impl Dat {
    /// JOINT data: j1…j8 (rad); unused joints 0.
    pub fn joints(q: &[f64]) -> Self {
        let mut d = [0u8; 40];
        for (i, v) in q.iter().take(8).enumerate() {
            d[4 * i..4 * i + 4].copy_from_slice(&(*v as f32).to_le_bytes());
        }
        Self(d)
    }

    /// The JOINT view: j1…j8 (rad).
    pub fn as_joints(&self) -> [f32; 8] {
        std::array::from_fn(|i| f32::from_le_bytes(self.word(i)))
    }

    /// POSE data.
    pub fn pose(p: &Pose) -> Self {
        let mut d = [0u8; 40];
        for (i, v) in p.xyzabc.iter().chain(&p.l).enumerate() {
            d[4 * i..4 * i + 4].copy_from_slice(&v.to_le_bytes());
        }
        d[32..36].copy_from_slice(&p.sflg[0].to_le_bytes());
        d[36..40].copy_from_slice(&p.sflg[1].to_le_bytes());
        Self(d)
    }

    /// The POSE view.
    pub fn as_pose(&self) -> Pose {
        Pose {
            xyzabc: std::array::from_fn(|i| f32::from_le_bytes(self.word(i))),
            l: std::array::from_fn(|i| f32::from_le_bytes(self.word(6 + i))),
            sflg: [
                u32::from_le_bytes(self.word(8)),
                u32::from_le_bytes(self.word(9)),
            ],
        }
    }

    fn word(&self, i: usize) -> [u8; 4] {
        [
            self.0[4 * i],
            self.0[4 * i + 1],
            self.0[4 * i + 2],
            self.0[4 * i + 3],
        ]
    }
}

/// One packet, either direction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Packet {
    /// `Command` ([`CMD_NULL`], [`CMD_MOVE`], [`CMD_END`]).
    pub command: u16,
    /// `SendType`: type of `dat` ([`data_type`]).
    pub send_type: u16,
    /// `RecvType`: monitor type of `dat` in the reply.
    pub recv_type: u16,
    /// `dat`.
    pub dat: Dat,
    /// `SendIOType`.
    pub send_io_type: u16,
    /// `RecvIOType`.
    pub recv_io_type: u16,
    /// `BitTop`.
    pub bit_top: u16,
    /// `BitMask`.
    pub bit_mask: u16,
    /// `IoData`.
    pub io_data: u16,
    /// `TCount`.
    pub tcount: u16,
    /// `CCount`.
    pub ccount: u32,
    /// `RecvType1..3`.
    pub recv_type_n: [u16; 3],
    /// `dat1..3`.
    pub dat_n: [Dat; 3],
}

/// A datagram that is not a packet.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PacketError {
    /// Wrong size.
    #[error("MXT packet of {0} bytes (expected {PACKET_LEN})")]
    Size(usize),
    /// A type field outside the protocol's values.
    #[error("MXT packet field {field} = {value} (expected 0..={max})")]
    Field {
        /// Field name.
        field: &'static str,
        /// Value found.
        value: u16,
        /// Largest valid value.
        max: u16,
    },
    /// A command other than NULL, MOVE, END.
    #[error("MXT packet Command = {0} (expected 0 NULL, 1 MOVE or 255 END)")]
    Command(u16),
}

fn put16(b: &mut [u8; PACKET_LEN], at: usize, v: u16) {
    b[at..at + 2].copy_from_slice(&v.to_le_bytes());
}

fn get16(b: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([b[at], b[at + 1]])
}

fn dat_at(b: &[u8], at: usize) -> Dat {
    let mut d = [0u8; 40];
    d.copy_from_slice(&b[at..at + 40]);
    Dat(d)
}

impl Packet {
    /// The 196 bytes on the wire (reserved fields zero).
    pub fn encode(&self) -> [u8; PACKET_LEN] {
        use offset::*;
        let mut b = [0u8; PACKET_LEN];
        put16(&mut b, COMMAND, self.command);
        put16(&mut b, SEND_TYPE, self.send_type);
        put16(&mut b, RECV_TYPE, self.recv_type);
        b[DAT..DAT + 40].copy_from_slice(&self.dat.0);
        put16(&mut b, SEND_IO_TYPE, self.send_io_type);
        put16(&mut b, RECV_IO_TYPE, self.recv_io_type);
        put16(&mut b, BIT_TOP, self.bit_top);
        put16(&mut b, BIT_MASK, self.bit_mask);
        put16(&mut b, IO_DATA, self.io_data);
        put16(&mut b, TCOUNT, self.tcount);
        b[CCOUNT..CCOUNT + 4].copy_from_slice(&self.ccount.to_le_bytes());
        for k in 0..3 {
            put16(&mut b, RECV_TYPE_N[k], self.recv_type_n[k]);
            b[DAT_N[k]..DAT_N[k] + 40].copy_from_slice(&self.dat_n[k].0);
        }
        b
    }

    /// Parses a datagram; rejects other sizes, unknown commands and type numbers.
    pub fn decode(b: &[u8]) -> Result<Self, PacketError> {
        use offset::*;
        if b.len() != PACKET_LEN {
            return Err(PacketError::Size(b.len()));
        }
        let typ = |field: &'static str, at: usize| {
            let value = get16(b, at);
            if value > data_type::MAX {
                Err(PacketError::Field {
                    field,
                    value,
                    max: data_type::MAX,
                })
            } else {
                Ok(value)
            }
        };
        let command = get16(b, COMMAND);
        if !matches!(command, CMD_NULL | CMD_MOVE | CMD_END) {
            return Err(PacketError::Command(command));
        }
        Ok(Self {
            command,
            send_type: typ("SendType", SEND_TYPE)?,
            recv_type: typ("RecvType", RECV_TYPE)?,
            dat: dat_at(b, DAT),
            send_io_type: get16(b, SEND_IO_TYPE),
            recv_io_type: get16(b, RECV_IO_TYPE),
            bit_top: get16(b, BIT_TOP),
            bit_mask: get16(b, BIT_MASK),
            io_data: get16(b, IO_DATA),
            tcount: get16(b, TCOUNT),
            ccount: u32::from_le_bytes([b[CCOUNT], b[CCOUNT + 1], b[CCOUNT + 2], b[CCOUNT + 3]]),
            recv_type_n: [
                typ("RecvType1", RECV_TYPE_N[0])?,
                typ("RecvType2", RECV_TYPE_N[1])?,
                typ("RecvType3", RECV_TYPE_N[2])?,
            ],
            dat_n: [
                dat_at(b, DAT_N[0]),
                dat_at(b, DAT_N[1]),
                dat_at(b, DAT_N[2]),
            ],
        })
    }

    /// The data of monitor type `t` in a reply: `dat` if `RecvType` is `t`, else the first
    /// `datN` whose `RecvTypeN` is `t`.
    pub fn monitor(&self, t: u16) -> Option<&Dat> {
        if self.recv_type == t {
            return Some(&self.dat);
        }
        (0..3)
            .find(|&k| self.recv_type_n[k] == t)
            .map(|k| &self.dat_n[k])
    }
}
