//! The wrist sensor head: a ring of ST VL53L1X time-of-flight sensors (paper §2.3.3, Figures
//! 5–6) ray-cast against the obstacles, never against the robot. Each sensor returns a range and
//! a range status like the chip; the head samples all sensors at its own rate (15 Hz), encodes
//! the sample as the serial frame of [`crate::protocol::head_frame`] and delivers it after a
//! latency, and the value is held until the next frame arrives, whatever the control period.
//!
//! The model (datasheet facts and assumptions: the reference notes, `robot-sensor-protocol.md` §3;
//! choices: `docs/faithfulness.md`), per sensor and sample:
//! - `rays` directions spread uniformly over the solid angle of a cone of full angle `fov_deg`
//!   around the sensor axis (a sunflower pattern);
//! - every ray hitting an obstacle surface at range `r` with incidence angle `θ` returns weight
//!   `w = ρ cos θ / r²`; the chip reports the weighted mean range `Σ w r / Σ w` (it averages
//!   all photon times, so two targets in one cone read in between);
//! - signal `S = Σ w / rays` (1/m²) below `min_signal_per_m2`, or no hit: no target (status 2,
//!   range `8192 − 2` mm);
//! - mean range below `min_range_m` (40 mm): `below_min` decides (clamped to 40 mm with status
//!   0, as the chip's wrong-but-valid values in Short/Medium mode, or status 2);
//! - beyond `near_max_fraction · mode_max_m`: status 4 (out of bounds) with probability
//!   `p_out_of_bounds`;
//! - Gaussian noise `σ = noise_sigma0_m + noise_slope · r`, a fixed per-sensor offset, range
//!   quantised to millimetres; a frame repeats the previous readings with probability
//!   `p_dropout`.
//!
//! The host takes `d_obs` as the smallest valid (status 0) reading within `max_range_m`
//! (1.5 m), as the paper does.
//!
//! Beyond the paper's head, sensors may sit on other links of the arm (`rings`, or a mount's
//! `link`): a ring on the forearm sees what the wrist ring cannot. Such a head is built on the
//! robot model ([`SensorHead::on_arm`]) and sampled with the arm's chain frames ([`ArmPose`]).

use nalgebra::{Isometry3, Point3, Unit, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

use super::check::{self, FieldError};
use super::obstacle::Scene;
use super::robot::RobotModel;
use crate::protocol::head_frame::{self, FrameDecoder, HeadFrame, RawReading, MAX_SENSORS};

/// VL53L1X range status: valid.
pub const STATUS_VALID: u8 = 0;
/// VL53L1X range status: signal fail (no target, too few photons).
pub const STATUS_SIGNAL_FAIL: u8 = 2;
/// VL53L1X range status: out of bounds (near the mode's maximum range).
pub const STATUS_OUT_OF_BOUNDS: u8 = 4;
/// The range the chip reports without a target, for status `s`: `8192 − s` mm.
pub fn no_target_mm(status: u8) -> u16 {
    8192 - u16::from(status)
}

/// What a sensor reports for a target closer than `min_range_m`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum BelowMin {
    /// `min_range_m` with status 0 (Short/Medium mode: detected, range wrong, no error flag).
    #[default]
    Clamp,
    /// No target, status 2 (Long mode).
    SignalFail,
}

/// One sensor's mount: on the head, in the TCP frame (z = tool axis, pointing out of the
/// flange), or on another link of the arm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorMount {
    /// Position of the sensor's aperture (m, in the frame of `link`).
    pub position_m: [f64; 3],
    /// Viewing direction (in the frame of `link`; normalised on use).
    pub direction: [f64; 3],
    /// The URDF link the sensor is fixed to, its position and direction given in that link's
    /// frame (the frame its collision origins are given in); `None` = the TCP frame (the
    /// wrist head).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub link: Option<String>,
}

/// A further ring of sensors on one link of the arm (e.g. the forearm), around the link
/// frame's z axis, every sensor pointing radially outwards: sensing for the links behind the
/// wrist head, which its ring cannot see.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorRing {
    /// The URDF link the ring is fixed to (e.g. `"link4"`, the RV-12SDL's forearm).
    pub link: String,
    /// Sensors on the ring.
    pub count: usize,
    /// Ring radius (m): the link's outer surface (the RV-12SDL forearm capsule has 0.06 m).
    pub radius_m: f64,
    /// Ring centre along the link frame's z axis (m).
    pub offset_m: f64,
    /// Azimuth of the ring's first sensor about z from the link frame's x axis (deg); the
    /// others follow every 360°/count.
    #[serde(default)]
    pub first_azimuth_deg: f64,
    /// Tilt of every sensor axis from the ring plane towards +z (deg; 0 = radial).
    #[serde(default)]
    pub tilt_deg: f64,
}

/// Mounts of a ring of `count` sensors of radius `r` (m) at `z` (m) around a frame's z axis,
/// radial, tilted by `tilt_deg` towards +z.
fn ring_mounts(
    count: usize,
    r: f64,
    z: f64,
    first_azimuth_deg: f64,
    tilt_deg: f64,
    link: Option<&str>,
) -> impl Iterator<Item = SensorMount> + '_ {
    let (st, ct) = tilt_deg.to_radians().sin_cos();
    (0..count).map(move |i| {
        let phi = (first_azimuth_deg + 360.0 * i as f64 / count as f64).to_radians();
        let (s, c) = phi.sin_cos();
        SensorMount {
            position_m: [r * c, r * s, z],
            direction: [ct * c, ct * s, st],
            link: link.map(str::to_string),
        }
    })
}

/// Where a head's mounts are at one instant: the TCP pose and the arm's chain frames (base
/// frame, m). A head on the TCP alone needs no chain.
#[derive(Debug, Clone, Copy)]
pub struct ArmPose<'a> {
    /// TCP pose.
    pub tcp: &'a Isometry3<f64>,
    /// Chain frames (index 0 = base, k = after joint k), as `RobotModel::frames` gives them;
    /// may be empty when every mount is on the TCP.
    pub chain: &'a [Isometry3<f64>],
}

impl<'a> From<&'a Isometry3<f64>> for ArmPose<'a> {
    fn from(tcp: &'a Isometry3<f64>) -> Self {
        Self { tcp, chain: &[] }
    }
}

/// The sensor head's configuration. Defaults: the paper's ten VL53L1X on one ring around the
/// head, pointing radially outwards (layout and every assumption in `docs/faithfulness.md`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorHeadConfig {
    /// Sensors on the ring (paper: 10).
    pub count: usize,
    /// Ring radius (m): the head's outer surface (the `sensor_head` collider has 0.045 m).
    pub ring_radius_m: f64,
    /// Ring centre along the tool axis from the TCP (m; negative = towards the flange). Default
    /// −0.05, the middle of the 0.10 m head.
    pub ring_offset_m: f64,
    /// Azimuth of sensor 0 about the tool axis from the TCP frame's x axis (deg); the others
    /// follow every 360°/count.
    pub first_azimuth_deg: f64,
    /// Tilt of every sensor axis from the ring plane towards the tool direction (deg; 0 =
    /// radial).
    pub tilt_deg: f64,
    /// Explicit mounts; when set they replace the ring (`count` must match).
    pub mounts: Option<Vec<SensorMount>>,
    /// Further rings on other links of the arm (default none, the paper's head); their sensors
    /// follow the head's `count` in the frame, ring by ring. Needs the simulated arm (the
    /// hardware head link carries the wrist head only).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub rings: Vec<SensorRing>,
    /// Full cone angle of each sensor (deg; datasheet: 27).
    pub fov_deg: f64,
    /// Rays cast per sensor and sample.
    pub rays: usize,
    /// Host-side range cap for `d_obs` (m; paper: 1.5).
    pub max_range_m: f64,
    /// Maximum range of the chip's distance mode (m; rays are cast this far). Default 3.6, Long
    /// mode in the dark.
    pub mode_max_m: f64,
    /// Minimum specified distance (m; datasheet: 0.04).
    pub min_range_m: f64,
    /// Behaviour below `min_range_m`.
    pub below_min: BelowMin,
    /// Reflectance ρ of every obstacle surface (0, 1].
    pub reflectance: f64,
    /// Signal `Σ ρ cos θ / r² / rays` (1/m²) below which there is no target. Default 0.02: a
    /// ρ = 0.5 target filling a tenth of the cone at 1.5 m.
    pub min_signal_per_m2: f64,
    /// Fraction of `mode_max_m` beyond which status 4 may be reported.
    pub near_max_fraction: f64,
    /// Probability of status 4 beyond `near_max_fraction · mode_max_m`.
    pub p_out_of_bounds: f64,
    /// Noise σ at zero range (m).
    pub noise_sigma0_m: f64,
    /// Growth of the noise σ with range (m per m).
    pub noise_slope: f64,
    /// σ of the fixed per-sensor offsets, drawn once per head (m); ignored with `offsets_m`.
    pub offset_sigma_m: f64,
    /// Explicit per-sensor offsets (m), one per sensor.
    pub offsets_m: Option<Vec<f64>>,
    /// Probability that a frame repeats the previous readings.
    pub p_dropout: f64,
    /// Sampling rate of the head (Hz; paper: 15).
    pub rate_hz: f64,
    /// Time from a sample's start to its frame's arrival at the host (s): the 50 ms timing
    /// budget plus ~3 ms of UART transfer.
    pub latency_s: f64,
    /// Time of the first sample after an episode start (s).
    pub phase_s: f64,
}

impl Default for SensorHeadConfig {
    fn default() -> Self {
        Self {
            count: 10,
            ring_radius_m: 0.045,
            ring_offset_m: -0.05,
            first_azimuth_deg: 0.0,
            tilt_deg: 0.0,
            mounts: None,
            rings: Vec::new(),
            fov_deg: 27.0,
            rays: 16,
            max_range_m: 1.5,
            mode_max_m: 3.6,
            min_range_m: 0.04,
            below_min: BelowMin::Clamp,
            reflectance: 0.5,
            min_signal_per_m2: 0.02,
            near_max_fraction: 0.9,
            p_out_of_bounds: 0.1,
            noise_sigma0_m: 0.004,
            noise_slope: 0.0075,
            offset_sigma_m: 0.003,
            offsets_m: None,
            p_dropout: 0.01,
            rate_hz: 15.0,
            latency_s: 0.053,
            phase_s: 0.0,
        }
    }
}

/// An error of the sensor head's field `field` (the path below `sensor_head`).
fn head_err(field: &str, expected: &str, found: String) -> FieldError {
    FieldError::new(format!("sensor_head.{field}"), expected, found)
}

impl SensorHeadConfig {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), FieldError> {
        self.validate_layout()?;
        self.validate_signal()
    }

    /// Checks where the sensors sit and look: counts, rings, mounts, offsets, cone.
    fn validate_layout(&self) -> Result<(), FieldError> {
        let err = head_err;
        let nonneg =
            |field: &str, v: f64| check::non_negative(v).map_err(|e| err(field, e, v.to_string()));
        if self.count == 0 || self.total_count() > MAX_SENSORS {
            return Err(err(
                "count",
                &format!("1 to {MAX_SENSORS} sensors, rings included"),
                self.total_count().to_string(),
            ));
        }
        self.validate_rings()?;
        if let Some(m) = &self.mounts {
            if m.len() != self.count {
                return Err(err(
                    "mounts",
                    &format!("{} mounts (count)", self.count),
                    m.len().to_string(),
                ));
            }
            for (i, s) in m.iter().enumerate() {
                let n = Vector3::from(s.direction).norm();
                if !(n > 1e-9 && n.is_finite()) || s.position_m.iter().any(|v| !v.is_finite()) {
                    return Err(err(
                        &format!("mounts[{i}]"),
                        "a finite position and a non-zero direction",
                        format!("{s:?}"),
                    ));
                }
            }
        }
        if let Some(o) = &self.offsets_m {
            if o.len() != self.total_count() || o.iter().any(|v| !v.is_finite()) {
                return Err(err(
                    "offsets_m",
                    &format!("{} finite offsets (m)", self.total_count()),
                    format!("{o:?}"),
                ));
            }
        }
        nonneg("ring_radius_m", self.ring_radius_m)?;
        for (f, v) in [
            ("ring_offset_m", self.ring_offset_m),
            ("first_azimuth_deg", self.first_azimuth_deg),
            ("tilt_deg", self.tilt_deg),
        ] {
            if !v.is_finite() {
                return Err(err(f, "a finite number", v.to_string()));
            }
        }
        if !(self.fov_deg > 0.0 && self.fov_deg < 180.0) {
            return Err(err(
                "fov_deg",
                "an angle in (0, 180)",
                self.fov_deg.to_string(),
            ));
        }
        if self.rays == 0 {
            return Err(err("rays", "at least 1", "0".into()));
        }
        Ok(())
    }

    /// Checks each ring of sensors.
    fn validate_rings(&self) -> Result<(), FieldError> {
        let err = head_err;
        let nonneg =
            |field: &str, v: f64| check::non_negative(v).map_err(|e| err(field, e, v.to_string()));
        for (i, r) in self.rings.iter().enumerate() {
            let f = |name: &str| format!("rings[{i}].{name}");
            if r.count == 0 {
                return Err(err(&f("count"), "at least 1 sensor", "0".into()));
            }
            nonneg(&f("radius_m"), r.radius_m)?;
            for (name, v) in [
                ("offset_m", r.offset_m),
                ("first_azimuth_deg", r.first_azimuth_deg),
                ("tilt_deg", r.tilt_deg),
            ] {
                if !v.is_finite() {
                    return Err(err(&f(name), "a finite number", v.to_string()));
                }
            }
        }
        Ok(())
    }

    /// Checks what the sensors measure: ranges, signal, noise, timing.
    fn validate_signal(&self) -> Result<(), FieldError> {
        let err = head_err;
        let pos =
            |field: &str, v: f64| check::positive(v).map_err(|e| err(field, e, v.to_string()));
        let nonneg =
            |field: &str, v: f64| check::non_negative(v).map_err(|e| err(field, e, v.to_string()));
        let prob =
            |field: &str, v: f64| check::probability(v).map_err(|e| err(field, e, v.to_string()));
        pos("max_range_m", self.max_range_m)?;
        pos("mode_max_m", self.mode_max_m)?;
        if self.mode_max_m > 8.0 {
            return Err(err(
                "mode_max_m",
                "at most 8 m (ranges are u16 millimetres below 8190)",
                self.mode_max_m.to_string(),
            ));
        }
        nonneg("min_range_m", self.min_range_m)?;
        if !(self.reflectance > 0.0 && self.reflectance <= 1.0) {
            return Err(err(
                "reflectance",
                "a reflectance in (0, 1]",
                self.reflectance.to_string(),
            ));
        }
        nonneg("min_signal_per_m2", self.min_signal_per_m2)?;
        prob("near_max_fraction", self.near_max_fraction)?;
        prob("p_out_of_bounds", self.p_out_of_bounds)?;
        nonneg("noise_sigma0_m", self.noise_sigma0_m)?;
        nonneg("noise_slope", self.noise_slope)?;
        nonneg("offset_sigma_m", self.offset_sigma_m)?;
        prob("p_dropout", self.p_dropout)?;
        pos("rate_hz", self.rate_hz)?;
        nonneg("latency_s", self.latency_s)?;
        nonneg("phase_s", self.phase_s)?;
        Ok(())
    }

    /// Sensors in all: the head's `count` and every ring's.
    pub fn total_count(&self) -> usize {
        self.count + self.rings.iter().map(|r| r.count).sum::<usize>()
    }

    /// The mounts: the head's (the explicit list or its ring), then every further ring's.
    pub fn resolved_mounts(&self) -> Vec<SensorMount> {
        let mut out: Vec<SensorMount> = match &self.mounts {
            Some(m) => m.clone(),
            None => ring_mounts(
                self.count,
                self.ring_radius_m,
                self.ring_offset_m,
                self.first_azimuth_deg,
                self.tilt_deg,
                None,
            )
            .collect(),
        };
        for r in &self.rings {
            out.extend(ring_mounts(
                r.count,
                r.radius_m,
                r.offset_m,
                r.first_azimuth_deg,
                r.tilt_deg,
                Some(&r.link),
            ));
        }
        out
    }
}

/// Ray directions of one sensor in its own frame (z = axis): `n` directions uniform in solid
/// angle over a cone of half angle `half_angle_rad` (sunflower pattern: equal-area rings, golden
/// angle azimuths).
pub fn cone_rays(n: usize, half_angle_rad: f64) -> Vec<Vector3<f64>> {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    let cos_max = half_angle_rad.cos();
    (0..n)
        .map(|k| {
            let cos_t = if n == 1 {
                1.0
            } else {
                1.0 - (k as f64 + 0.5) / n as f64 * (1.0 - cos_max)
            };
            let sin_t = (1.0 - cos_t * cos_t).max(0.0).sqrt();
            let (s, c) = (k as f64 * golden).sin_cos();
            Vector3::new(sin_t * c, sin_t * s, cos_t)
        })
        .collect()
}

/// Whether the ray `origin + t·dir`, `0 ≤ t ≤ t_max`, meets the box `[lo, hi]` (slab test).
fn ray_meets_box(
    origin: &Vector3<f64>,
    dir: &Vector3<f64>,
    lo: &Vector3<f64>,
    hi: &Vector3<f64>,
    t_max: f64,
) -> bool {
    let (mut t0, mut t1) = (0.0f64, t_max);
    for k in 0..3 {
        if dir[k].abs() < 1e-12 {
            if origin[k] < lo[k] || origin[k] > hi[k] {
                return false;
            }
            continue;
        }
        let inv = 1.0 / dir[k];
        let (a, b) = ((lo[k] - origin[k]) * inv, (hi[k] - origin[k]) * inv);
        let (a, b) = if a <= b { (a, b) } else { (b, a) };
        t0 = t0.max(a);
        t1 = t1.min(b);
        if t0 > t1 + 1e-9 {
            return false;
        }
    }
    true
}

/// One sensor's delivered reading, with the geometry it was taken at.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reading {
    /// Range (m) as reported (`8192 − status` mm when there is no target).
    pub range_m: f64,
    /// Range status (0 valid).
    pub status: u8,
    /// Sensor aperture at the sample (m, base frame).
    pub origin_m: [f64; 3],
    /// Unit viewing direction at the sample (base frame).
    pub direction: [f64; 3],
}

impl Reading {
    /// Whether the host uses this reading: status 0 within `max_range_m`.
    pub fn usable(&self, max_range_m: f64) -> bool {
        self.status == STATUS_VALID && self.range_m <= max_range_m
    }

    /// The obstacle point the reading implies: aperture + range along the axis (m, base frame).
    pub fn point_m(&self) -> [f64; 3] {
        [0, 1, 2].map(|i| self.origin_m[i] + self.direction[i] * self.range_m)
    }
}

struct Mount {
    /// The chain frame the sensor moves with and the link's pose in it; `None` = the TCP.
    on: Option<(usize, Isometry3<f64>)>,
    origin: Point3<f64>,
    axis: Unit<Vector3<f64>>,
    rot: UnitQuaternion<f64>,
}

struct Pending {
    deliver_s: f64,
    bytes: Vec<u8>,
    tcp: Isometry3<f64>,
    chain: Vec<Isometry3<f64>>,
}

/// The pose of the frame `m` is fixed to with the arm at `at`. A link mount without the chain
/// (a caller that gave the TCP only) falls back to the TCP.
fn mount_frame(m: &Mount, at: &ArmPose) -> Isometry3<f64> {
    match m.on {
        Some((k, link)) => at.chain.get(k).map_or(*at.tcp, |f| f * link),
        None => *at.tcp,
    }
}

/// The simulated head: chip model, sampling clock, serial frames and delivery.
pub struct SensorHead {
    cfg: SensorHeadConfig,
    mounts: Vec<Mount>,
    rays: Vec<Vector3<f64>>,
    offsets: Vec<f64>,
    rng: ChaCha8Rng,
    next_k: u64,
    seq: u16,
    last_raw: Vec<RawReading>,
    pending: VecDeque<Pending>,
    decoder: FrameDecoder,
    current: Vec<Reading>,
    frames_delivered: u64,
    /// Scratch: world AABBs (min, max corner; m) of the present parts.
    boxes: Vec<(Vector3<f64>, Vector3<f64>)>,
    /// Scratch: the parts in front of the current sensor, with their AABBs.
    candidates: Vec<Candidate>,
}

impl SensorHead {
    /// Builds a head on the TCP alone from a validated configuration; `seed` seeds offsets,
    /// noise and dropouts. A mount on another link is refused: that needs [`Self::on_arm`].
    pub fn new(cfg: SensorHeadConfig, seed: u64) -> Result<Self, FieldError> {
        Self::build(cfg, seed, None)
    }

    /// Builds a head whose mounts may sit on any link of `model` (by URDF link name); its
    /// samples then need the arm's chain frames ([`ArmPose::chain`]).
    pub fn on_arm(
        cfg: SensorHeadConfig,
        seed: u64,
        model: &RobotModel,
    ) -> Result<Self, FieldError> {
        Self::build(cfg, seed, Some(model))
    }

    fn build(
        cfg: SensorHeadConfig,
        seed: u64,
        model: Option<&RobotModel>,
    ) -> Result<Self, FieldError> {
        cfg.validate()?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        check_links(&cfg, model)?;
        let mounts: Vec<Mount> = cfg
            .resolved_mounts()
            .iter()
            .map(|m| place_mount(m, model))
            .collect();
        let offsets = match &cfg.offsets_m {
            Some(o) => o.clone(),
            None => {
                let n = Normal::new(0.0, cfg.offset_sigma_m.max(0.0))
                    .unwrap_or_else(|_| Normal::new(0.0, 0.0).expect("σ = 0 is valid"));
                (0..cfg.total_count()).map(|_| n.sample(&mut rng)).collect()
            }
        };
        let rays = cone_rays(cfg.rays, cfg.fov_deg.to_radians() / 2.0);
        let n = mounts.len();
        Ok(Self {
            mounts,
            rays,
            offsets,
            rng,
            next_k: 0,
            seq: 0,
            last_raw: vec![
                RawReading {
                    range_mm: no_target_mm(STATUS_SIGNAL_FAIL),
                    status: STATUS_SIGNAL_FAIL,
                };
                n
            ],
            pending: VecDeque::new(),
            decoder: FrameDecoder::expecting(n),
            current: Vec::new(),
            frames_delivered: 0,
            boxes: Vec::new(),
            candidates: Vec::new(),
            cfg,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &SensorHeadConfig {
        &self.cfg
    }

    /// Number of sensors.
    pub fn count(&self) -> usize {
        self.mounts.len()
    }

    /// The fixed per-sensor offsets (m).
    pub fn offsets_m(&self) -> &[f64] {
        &self.offsets
    }

    /// Sensor `i`'s aperture and unit axis in the base frame with the arm at `at`.
    pub fn sensor_pose<'a>(
        &self,
        i: usize,
        at: impl Into<ArmPose<'a>>,
    ) -> (Point3<f64>, Vector3<f64>) {
        let m = &self.mounts[i];
        let f = mount_frame(m, &at.into());
        (f * m.origin, f.rotation * m.axis.into_inner())
    }

    /// Sensor `i`'s ray directions (unit, base frame) with the arm at `at`.
    pub fn ray_directions<'a>(&self, i: usize, at: impl Into<ArmPose<'a>>) -> Vec<Vector3<f64>> {
        let m = &self.mounts[i];
        let rot = mount_frame(m, &at.into()).rotation * m.rot;
        self.rays.iter().map(|r| rot * r).collect()
    }

    /// One instantaneous reading of every sensor (the chip model, with noise) with the arm at
    /// `at` and the obstacles present in `scene`. Only obstacles are cast against: the head
    /// never sees the robot.
    pub fn measure<'a>(&mut self, at: impl Into<ArmPose<'a>>, scene: &Scene) -> Vec<RawReading> {
        let at = at.into();
        let Self {
            cfg: c,
            mounts,
            rays,
            offsets,
            rng,
            boxes,
            candidates,
            ..
        } = self;
        // World AABBs of the present parts, once per sample: the cheap tests below skip parry
        // for every sensor and ray that cannot hit a part.
        boxes.clear();
        boxes.extend(scene.present_parts().map(|(pose, shape)| {
            let bb = shape.compute_aabb(pose);
            let v = |p: parry3d::math::Vector| {
                Vector3::new(f64::from(p.x), f64::from(p.y), f64::from(p.z))
            };
            (v(bb.mins), v(bb.maxs))
        }));
        let mut out = Vec::with_capacity(mounts.len());
        for (i, m) in mounts.iter().enumerate() {
            let frame = mount_frame(m, &at);
            let origin = frame * m.origin;
            let axis = frame.rotation * m.axis.into_inner();
            let rot = (frame.rotation * m.rot).to_rotation_matrix();
            let o32 = parry3d::math::Vector::new(origin.x as f32, origin.y as f32, origin.z as f32);
            // A part can be seen only if some corner of its box lies in front of the aperture.
            candidates.clear();
            for (part, (lo, hi)) in scene.present_parts().zip(boxes.iter()) {
                let in_front = (0..8).any(|k| {
                    let corner = Vector3::new(
                        if k & 1 == 0 { lo.x } else { hi.x },
                        if k & 2 == 0 { lo.y } else { hi.y },
                        if k & 4 == 0 { lo.z } else { hi.z },
                    );
                    (corner - origin.coords).dot(&axis) > 0.0
                });
                if in_front {
                    candidates.push((part.0, part.1.clone(), *lo, *hi));
                }
            }
            let (mut sw, mut swr) = (0.0f64, 0.0f64);
            if !candidates.is_empty() {
                for r in rays.iter() {
                    let d = rot * r;
                    let ray = parry3d::query::Ray::new(
                        o32,
                        parry3d::math::Vector::new(d.x as f32, d.y as f32, d.z as f32),
                    );
                    let best = nearest_hit(candidates, &ray, &origin.coords, &d, c.mode_max_m);
                    if let Some((r, cos_inc)) = best {
                        // A ray starting inside an obstacle (r = 0) counts as the nearest
                        // possible return.
                        let r = r.max(1e-4);
                        let w = c.reflectance * cos_inc.max(1e-3) / (r * r);
                        sw += w;
                        swr += w * r;
                    }
                }
            }
            out.push(reading(c, sw, swr, rays.len(), offsets[i], rng));
        }
        out
    }

    fn period_s(&self) -> f64 {
        1.0 / self.cfg.rate_hz
    }

    fn sample_time(&self, k: u64) -> f64 {
        self.cfg.phase_s + k as f64 * self.period_s()
    }

    /// Starts an episode at time 0: the head has been running, so a frame of the current scene is
    /// available at once; the next sample is taken at `phase_s` (or one period later when the
    /// phase is 0).
    pub fn reset<'a>(&mut self, at: impl Into<ArmPose<'a>>, scene: &Scene) {
        let at = at.into();
        self.pending.clear();
        self.decoder = FrameDecoder::expecting(self.count());
        let raw = self.measure(at, scene);
        self.enqueue(0.0, raw, &at, true);
        self.deliver(0.0);
        self.next_k = u64::from(self.cfg.phase_s <= 0.0);
    }

    /// Takes every sample due in `[from_s, to_s)` from the state given (the simulated state at
    /// `from_s`, the latest one at or before those instants).
    pub fn sample_due<'a>(
        &mut self,
        from_s: f64,
        to_s: f64,
        at: impl Into<ArmPose<'a>>,
        scene: &Scene,
    ) {
        let at = at.into();
        while self.sample_time(self.next_k) < to_s - 1e-12 {
            let ts = self.sample_time(self.next_k).max(from_s);
            let raw = if self.rng.random::<f64>() < self.cfg.p_dropout {
                self.last_raw.clone()
            } else {
                self.measure(at, scene)
            };
            self.enqueue(ts, raw, &at, false);
            self.next_k += 1;
        }
    }

    fn enqueue(&mut self, ts: f64, raw: Vec<RawReading>, at: &ArmPose, immediate: bool) {
        let frame = HeadFrame {
            seq: self.seq,
            time_us: ((ts * 1e6) as u64 & 0xFFFF_FFFF) as u32,
            readings: raw.clone(),
        };
        self.seq = self.seq.wrapping_add(1);
        self.last_raw = raw;
        let mut bytes = Vec::with_capacity(head_frame::frame_len(frame.readings.len()));
        if head_frame::encode(&frame, &mut bytes).is_ok() {
            let deliver_s = if immediate {
                ts
            } else {
                ts + self.cfg.latency_s
            };
            self.pending.push_back(Pending {
                deliver_s,
                bytes,
                tcp: *at.tcp,
                chain: at.chain.to_vec(),
            });
        }
    }

    /// Delivers every frame that has arrived by `now_s`; the latest becomes the held reading.
    pub fn deliver(&mut self, now_s: f64) {
        while self
            .pending
            .front()
            .is_some_and(|p| p.deliver_s <= now_s + 1e-12)
        {
            let Some(p) = self.pending.pop_front() else {
                break;
            };
            for frame in self.decoder.push(&p.bytes) {
                self.current = frame
                    .readings
                    .iter()
                    .enumerate()
                    .map(|(i, r)| {
                        let (o, d) = self.sensor_pose(
                            i,
                            ArmPose {
                                tcp: &p.tcp,
                                chain: &p.chain,
                            },
                        );
                        Reading {
                            range_m: f64::from(r.range_mm) * 1e-3,
                            status: r.status,
                            origin_m: o.coords.into(),
                            direction: d.into(),
                        }
                    })
                    .collect();
                self.frames_delivered += 1;
            }
        }
    }

    /// The held readings (the latest delivered frame).
    pub fn readings(&self) -> &[Reading] {
        &self.current
    }

    /// Frames delivered since construction.
    pub fn frames_delivered(&self) -> u64 {
        self.frames_delivered
    }

    /// The host's `d_obs`: the smallest usable reading (m) and the vector from that sensor's
    /// aperture to the point it implies (m, base frame); `None` when no sensor sees a target.
    pub fn nearest(&self) -> Option<(f64, [f64; 3])> {
        self.current
            .iter()
            .filter(|r| r.usable(self.cfg.max_range_m))
            .min_by(|a, b| a.range_m.total_cmp(&b.range_m))
            .map(|r| (r.range_m, r.direction.map(|d| d * r.range_m)))
    }
}

/// A part in front of a sensor: its pose, its shape and its world box (min, max corner; m).
type Candidate = (
    parry3d::math::Pose,
    parry3d::shape::SharedShape,
    Vector3<f64>,
    Vector3<f64>,
);

/// The nearest part among `candidates` that `ray` (origin `o`, direction `d`) meets within
/// `max_m`: (range in m, cosine of the incidence angle).
fn nearest_hit(
    candidates: &[Candidate],
    ray: &parry3d::query::Ray,
    o: &Vector3<f64>,
    d: &Vector3<f64>,
    max_m: f64,
) -> Option<(f64, f64)> {
    let mut best: Option<(f64, f64)> = None;
    for (pose, shape, lo, hi) in candidates.iter() {
        let limit = best.map_or(max_m, |(b, _)| b);
        if !ray_meets_box(o, d, lo, hi, limit) {
            continue;
        }
        if let Some(hit) = shape.cast_ray_and_get_normal(pose, ray, limit as f32, true) {
            let toi = f64::from(hit.time_of_impact);
            if best.is_none_or(|(b, _)| toi < b) {
                let n = hit.normal;
                let cos_inc = -(f64::from(n.x) * d.x + f64::from(n.y) * d.y + f64::from(n.z) * d.z);
                best = Some((toi, cos_inc.clamp(0.0, 1.0)));
            }
        }
    }
    best
}

/// What the chip reports from the rays' summed return weight `sw` and weighted range `swr`
/// (over `n_rays` rays): no target under the signal floor or beyond the mode's range, the
/// clamped or refused minimum, else the mean range with the sensor's `offset` (m) and noise,
/// near the mode's maximum sometimes flagged out of bounds.
fn reading(
    c: &SensorHeadConfig,
    sw: f64,
    swr: f64,
    n_rays: usize,
    offset: f64,
    rng: &mut ChaCha8Rng,
) -> RawReading {
    let signal = sw / n_rays as f64;
    let no_target = RawReading {
        range_mm: no_target_mm(STATUS_SIGNAL_FAIL),
        status: STATUS_SIGNAL_FAIL,
    };
    if sw <= 0.0 || signal < c.min_signal_per_m2 {
        no_target
    } else {
        let r_mean = swr / sw;
        if r_mean < c.min_range_m {
            match c.below_min {
                BelowMin::Clamp => RawReading {
                    range_mm: (c.min_range_m * 1e3).round() as u16,
                    status: STATUS_VALID,
                },
                BelowMin::SignalFail => no_target,
            }
        } else if r_mean > c.mode_max_m {
            no_target
        } else {
            let sigma = c.noise_sigma0_m + c.noise_slope * r_mean;
            let noise = if sigma > 0.0 {
                Normal::new(0.0, sigma)
                    .map(|n| n.sample(rng))
                    .unwrap_or(0.0)
            } else {
                0.0
            };
            let value = (r_mean + offset + noise).max(0.0);
            let status = if r_mean > c.near_max_fraction * c.mode_max_m
                && rng.random::<f64>() < c.p_out_of_bounds
            {
                STATUS_OUT_OF_BOUNDS
            } else {
                STATUS_VALID
            };
            RawReading {
                range_mm: (value * 1e3).round().min(8000.0) as u16,
                status,
            }
        }
    }
}

/// Every link the head's mounts and rings name must be a link of `model` (the simulated arm;
/// without one, only the wrist head): checked before any mount is placed.
fn check_links(cfg: &SensorHeadConfig, model: Option<&RobotModel>) -> Result<(), FieldError> {
    let named = cfg
        .mounts
        .iter()
        .flatten()
        .enumerate()
        .filter_map(|(i, m)| Some((format!("mounts[{i}].link"), m.link.as_ref()?)))
        .chain(
            cfg.rings
                .iter()
                .enumerate()
                .map(|(j, r)| (format!("rings[{j}].link"), &r.link)),
        );
    for (field, link) in named {
        let known = model.map(|m| m.link_frames.contains_key(link));
        if known != Some(true) {
            let expected = match model {
                Some(m) => format!(
                    "a link of the robot ({})",
                    m.link_frames.keys().cloned().collect::<Vec<_>>().join(", ")
                ),
                None => "a sensor on the TCP (mounts on arm links need the simulated arm; \
                         the hardware head carries the wrist head only)"
                    .into(),
            };
            return Err(head_err(&field, &expected, link.clone()));
        }
    }
    Ok(())
}

/// A sensor's mount: on its link's frame (the TCP when it names none), its aperture at the
/// position and its axis along the direction given; `rot` turns the cone's +z onto the axis.
fn place_mount(m: &SensorMount, model: Option<&RobotModel>) -> Mount {
    let on = m
        .link
        .as_ref()
        .zip(model)
        .and_then(|(link, model)| model.link_frames.get(link).copied());
    let axis = Unit::new_normalize(Vector3::from(m.direction));
    let rot = UnitQuaternion::rotation_between(&Vector3::z(), &axis).unwrap_or_else(|| {
        // Axis exactly −z: any half turn about a perpendicular axis.
        UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
    });
    Mount {
        on,
        origin: Point3::from(Vector3::from(m.position_m)),
        axis,
        rot,
    }
}
