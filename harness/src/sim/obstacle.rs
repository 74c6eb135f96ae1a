//! Obstacles: shapes, pose, appearance step and constant velocity, plus the ground-truth
//! measurements `d_obs` (TCP to nearest obstacle surface) and `c` (any link touches any obstacle).
//!
//! Units: metres, seconds, radians; base frame (x forward, z up).

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use parry3d::shape::SharedShape;
use serde::{Deserialize, Serialize};

use super::check::FieldError;
use super::robot::{to_parry, LinkShape};

/// Slack (m) for parry's f32 rounding in a lower bound that lets a collider be skipped.
const BOUND_SLACK_M: f64 = 1e-5;

/// The geometry of one obstacle. Vertical extents are along base z.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum ShapeSpec {
    /// Axis-aligned (before yaw) box; `size_m` = full extents x, y, z (m). Paper: 0.07 × 0.1 × 1.2.
    Cuboid {
        /// Full edge lengths along x, y, z (m).
        size_m: [f64; 3],
    },
    /// Vertical cylinder.
    Cylinder {
        /// Radius (m).
        radius_m: f64,
        /// Height along z (m).
        height_m: f64,
    },
    /// A human-like figure of capsules (legs, torso, arms) and a ball (head); the obstacle position
    /// is the point on the floor between the feet.
    Human {
        /// Standing height (m); default 1.7.
        #[serde(default = "default_human_height")]
        height_m: f64,
    },
    /// Several shapes moving together; each part has an offset from the obstacle position.
    Set {
        /// The parts.
        parts: Vec<PartSpec>,
    },
}

fn default_human_height() -> f64 {
    1.7
}

/// One part of a [`ShapeSpec::Set`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PartSpec {
    /// Offset of the part's reference point from the obstacle position (m).
    pub offset_m: [f64; 3],
    /// The part's shape (sets may not nest).
    pub shape: ShapeSpec,
}

/// A fully specified obstacle of one episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstacleSpec {
    /// Geometry.
    pub shape: ShapeSpec,
    /// Reference point at step 0 (m): the centre for cuboids and cylinders.
    pub position_m: [f64; 3],
    /// Rotation about z (rad).
    #[serde(default)]
    pub yaw_rad: f64,
    /// First step index at which the obstacle is present (0 = from the start).
    #[serde(default)]
    pub appear_step: u32,
    /// Constant velocity (m/s), applied from step 0 whether or not the obstacle is present yet.
    #[serde(default)]
    pub velocity_mps: [f64; 3],
    /// Steps during which the velocity applies; the obstacle then stands (e.g. a person who
    /// walks in and stops). `None` = moves for the whole episode.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub move_steps: Option<u32>,
    /// Index of an earlier obstacle of the episode that the TCP must have passed before this
    /// one appears (besides `appear_step`): "a second obstacle placed after the first was
    /// avoided". Passed = the TCP's progress along start → goal beyond that obstacle's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub appear_after: Option<usize>,
}

fn positive(field: &str, v: f64) -> Result<(), FieldError> {
    if v > 0.0 && v.is_finite() {
        Ok(())
    } else {
        Err(FieldError {
            field: field.into(),
            expected: "a positive finite length (m)".into(),
            found: v.to_string(),
        })
    }
}

impl ShapeSpec {
    /// The paper's simulation obstacle: a 0.07 × 0.1 × 1.2 m cuboid.
    pub fn paper_cuboid() -> Self {
        ShapeSpec::Cuboid {
            size_m: [0.07, 0.1, 1.2],
        }
    }

    /// The `kind` tag of the shape as written in scenario files.
    pub fn kind_name(&self) -> &'static str {
        match self {
            ShapeSpec::Cuboid { .. } => "cuboid",
            ShapeSpec::Cylinder { .. } => "cylinder",
            ShapeSpec::Human { .. } => "human",
            ShapeSpec::Set { .. } => "set",
        }
    }

    /// Checks sizes; `field` is the path used in errors.
    pub fn validate(&self, field: &str) -> Result<(), FieldError> {
        match self {
            ShapeSpec::Cuboid { size_m } => {
                for (i, v) in size_m.iter().enumerate() {
                    positive(&format!("{field}.size_m[{i}]"), *v)?;
                }
            }
            ShapeSpec::Cylinder { radius_m, height_m } => {
                positive(&format!("{field}.radius_m"), *radius_m)?;
                positive(&format!("{field}.height_m"), *height_m)?;
            }
            ShapeSpec::Human { height_m } => positive(&format!("{field}.height_m"), *height_m)?,
            ShapeSpec::Set { parts } => {
                if parts.is_empty() {
                    return Err(FieldError {
                        field: format!("{field}.parts"),
                        expected: "at least one part".into(),
                        found: "an empty list".into(),
                    });
                }
                for (i, p) in parts.iter().enumerate() {
                    if matches!(p.shape, ShapeSpec::Set { .. }) {
                        return Err(FieldError {
                            field: format!("{field}.parts[{i}].shape"),
                            expected: "cuboid, cylinder or human".into(),
                            found: "a nested set".into(),
                        });
                    }
                    if p.offset_m.iter().any(|v| !v.is_finite()) {
                        return Err(FieldError {
                            field: format!("{field}.parts[{i}].offset_m"),
                            expected: "finite numbers (m)".into(),
                            found: format!("{:?}", p.offset_m),
                        });
                    }
                    p.shape.validate(&format!("{field}.parts[{i}].shape"))?;
                }
            }
        }
        Ok(())
    }

    /// Half extents (m) of the axis-aligned box around the shape at zero yaw, relative to its
    /// reference point: (min corner, max corner).
    pub fn local_bounds(&self) -> ([f64; 3], [f64; 3]) {
        let parts = self.parts();
        let [lo, hi] = bounding_box(parts.iter().map(|(pose, shape)| (to_parry(pose), shape)));
        (lo, hi)
    }

    /// Convex parts (local pose relative to the obstacle reference point, shape).
    pub fn parts(&self) -> Vec<(Isometry3<f64>, SharedShape)> {
        // parry cylinders and `capsule_y` are along local y; rotate them to stand along z.
        let upright = UnitQuaternion::from_euler_angles(std::f64::consts::FRAC_PI_2, 0.0, 0.0);
        let at =
            |x: f64, y: f64, z: f64| Isometry3::from_parts(Translation3::new(x, y, z), upright);
        match self {
            ShapeSpec::Cuboid { size_m } => vec![(
                Isometry3::identity(),
                SharedShape::cuboid(
                    (size_m[0] / 2.0) as f32,
                    (size_m[1] / 2.0) as f32,
                    (size_m[2] / 2.0) as f32,
                ),
            )],
            ShapeSpec::Cylinder { radius_m, height_m } => vec![(
                at(0.0, 0.0, 0.0),
                SharedShape::cylinder((height_m / 2.0) as f32, *radius_m as f32),
            )],
            ShapeSpec::Human { height_m } => {
                let s = height_m / 1.7;
                let cap = |x: f64, y: f64, z0: f64, z1: f64, r: f64| {
                    (
                        Isometry3::translation(x * s, y * s, (z0 + z1) / 2.0 * s),
                        SharedShape::capsule_z(((z1 - z0) / 2.0 * s) as f32, (r * s) as f32),
                    )
                };
                vec![
                    cap(0.0, 0.10, 0.08, 0.80, 0.08),  // left leg
                    cap(0.0, -0.10, 0.08, 0.80, 0.08), // right leg
                    cap(0.0, 0.0, 0.95, 1.30, 0.16),   // torso
                    cap(0.0, 0.24, 0.85, 1.35, 0.05),  // left arm
                    cap(0.0, -0.24, 0.85, 1.35, 0.05), // right arm
                    (
                        Isometry3::translation(0.0, 0.0, 1.59 * s),
                        SharedShape::ball((0.11 * s) as f32), // head, top at 1.70 m
                    ),
                ]
            }
            ShapeSpec::Set { parts } => parts
                .iter()
                .flat_map(|p| {
                    let off = Isometry3::translation(p.offset_m[0], p.offset_m[1], p.offset_m[2]);
                    p.shape
                        .parts()
                        .into_iter()
                        .map(move |(pose, shape)| (off * pose, shape))
                })
                .collect(),
        }
    }
}

/// The outline of one convex obstacle part seen from above (for figures).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PartFootprint {
    /// Convex outline of the part's projection onto the x–y plane, counter-clockwise (m).
    pub xy_m: Vec<[f64; 2]>,
    /// Lowest and highest z of the part (m).
    pub z_m: [f64; 2],
}

impl ObstacleSpec {
    /// The world pose of the reference point at `t_s` seconds of motion.
    fn pose_at(&self, t_s: f64) -> Isometry3<f64> {
        let p = Vector3::from(self.position_m) + Vector3::from(self.velocity_mps) * t_s;
        Isometry3::from_parts(
            Translation3::from(p),
            UnitQuaternion::from_euler_angles(0.0, 0.0, self.yaw_rad),
        )
    }

    /// Top-view outlines of the parts where the obstacle stands after `t_s` seconds of motion
    /// (`t_s` = 0: at `position_m`). Each outline is the exact projection of a convex part,
    /// sampled at `n_dirs` support directions in the x–y plane (the support point of a convex
    /// body in an in-plane direction is the support point of its projection).
    pub fn footprint_xy(&self, t_s: f64, n_dirs: usize) -> Vec<PartFootprint> {
        let pose = self.pose_at(t_s);
        self.shape
            .parts()
            .into_iter()
            .filter_map(|(local, shape)| {
                let world = to_parry(&(pose * local));
                let support = shape.as_support_map()?;
                let mut xy: Vec<[f64; 2]> = Vec::with_capacity(n_dirs);
                for k in 0..n_dirs.max(3) {
                    let a = std::f32::consts::TAU * k as f32 / n_dirs.max(3) as f32;
                    let dir = parry3d::math::Vector::new(a.cos(), a.sin(), 0.0);
                    let q = support.support_point(&world, dir);
                    let q = [f64::from(q.x), f64::from(q.y)];
                    // Flat faces give the same support point for a range of directions.
                    if xy
                        .last()
                        .is_none_or(|l| (l[0] - q[0]).hypot(l[1] - q[1]) > 1e-6)
                    {
                        xy.push(q);
                    }
                }
                let bb = shape.compute_aabb(&world);
                Some(PartFootprint {
                    xy_m: xy,
                    z_m: [f64::from(bb.mins.z), f64::from(bb.maxs.z)],
                })
            })
            .collect()
    }

    /// Validates shape and numbers; `field` is the path used in errors.
    pub fn validate(&self, field: &str) -> Result<(), FieldError> {
        self.shape.validate(&format!("{field}.shape"))?;
        for (name, v) in [
            ("position_m", self.position_m),
            ("velocity_mps", self.velocity_mps),
        ] {
            if v.iter().any(|x| !x.is_finite()) {
                return Err(FieldError {
                    field: format!("{field}.{name}"),
                    expected: "three finite numbers".into(),
                    found: format!("{v:?}"),
                });
            }
        }
        if self.move_steps.is_some() && self.velocity_mps == [0.0; 3] {
            return Err(FieldError {
                field: format!("{field}.move_steps"),
                expected: "a non-zero velocity_mps to go with it".into(),
                found: "velocity_mps = [0, 0, 0]".into(),
            });
        }
        if !self.yaw_rad.is_finite() {
            return Err(FieldError {
                field: format!("{field}.yaw_rad"),
                expected: "a finite angle (rad)".into(),
                found: self.yaw_rad.to_string(),
            });
        }
        Ok(())
    }
}

/// The obstacles of a running episode, with their parts in world coordinates.
#[derive(Clone, Default)]
pub struct Scene {
    specs: Vec<ObstacleSpec>,
    parts: Vec<Vec<(Isometry3<f64>, SharedShape)>>,
    /// Per obstacle: present now, and its current world parts (parry poses).
    live: Vec<(bool, Vec<(parry3d::math::Pose, SharedShape)>)>,
    /// Per obstacle: has appeared (stays present from then on).
    appeared: Vec<bool>,
}

/// Ground-truth measurements of one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    /// Distance from the TCP to the nearest present obstacle surface (m); 0 inside; `absent` when none.
    pub d_obs_m: f64,
    /// Whether any link collider intersects any present obstacle.
    pub contact: bool,
    /// Smallest distance from any link collider to any present obstacle (m), for analysis.
    pub clearance_m: f64,
    /// Number of obstacles present.
    pub present: usize,
    /// Vector from the TCP to the nearest obstacle surface point (m); zeros when none is present
    /// within `absent_distance_m`.
    pub obstacle_vec_m: [f64; 3],
    /// The arm–obstacle point pair of `clearance_m` (for the clearance's gradient); `None`
    /// when not asked for, when no obstacle is present within `absent_distance_m` or when the
    /// two touch.
    pub nearest_pair: Option<ArmPair>,
    /// Axis-aligned bounding box (min, max corners, m, base frame) of the present obstacle
    /// nearest to the arm (for `observation.obstacle_extent`: which side of it leaves room);
    /// `None` when none is present within `absent_distance_m`.
    pub nearest_box_m: Option<[[f64; 3]; 2]>,
}

/// The closest points of an arm collider and an obstacle (m, base frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmPair {
    /// Chain frame the arm's point moves with (0 = base, k = after joint k).
    pub frame: usize,
    /// The point on the arm collider.
    pub arm_m: [f64; 3],
    /// The point on the obstacle (or the measured point).
    pub obstacle_m: [f64; 3],
}

impl Scene {
    /// Builds a scene from validated specs.
    pub fn new(specs: Vec<ObstacleSpec>) -> Self {
        let parts = specs.iter().map(|s| s.shape.parts()).collect();
        let appeared = vec![false; specs.len()];
        let mut scene = Self {
            specs,
            parts,
            live: Vec::new(),
            appeared,
        };
        scene.update(0, 0.0);
        scene
    }

    /// A scene of `specs` all present from the start (no appearance step, no waiting), placed
    /// where they stand at `step` (time `step · dt_s`): the scene that checks a pose against
    /// every obstacle of an episode.
    pub fn all_present(specs: &[ObstacleSpec], step: u32, dt_s: f64) -> Self {
        let mut scene = Self::new(
            specs
                .iter()
                .map(|o| ObstacleSpec {
                    appear_step: 0,
                    appear_after: None,
                    ..o.clone()
                })
                .collect(),
        );
        scene.update(step, dt_s);
        scene
    }

    /// Whether obstacle `i` has appeared.
    pub fn has_appeared(&self, i: usize) -> bool {
        self.appeared.get(i).copied().unwrap_or(false)
    }

    /// The specs of this scene.
    pub fn specs(&self) -> &[ObstacleSpec] {
        &self.specs
    }

    /// Moves obstacles to their pose at `step` (time `step · dt_s`); an obstacle appears at its
    /// `appear_step` and stays present (one with `appear_after` never appears here; see
    /// [`Scene::update_gated`]).
    pub fn update(&mut self, step: u32, dt_s: f64) {
        // Only the environment knows whether the TCP has passed an obstacle: one that waits
        // for that (`appear_after`) appears only through `update_gated`.
        let waits: Vec<bool> = self
            .specs
            .iter()
            .map(|s| s.appear_after.is_some())
            .collect();
        self.update_gated(step, dt_s, |i, _| !waits[i]);
    }

    /// As [`Scene::update`], but a due obstacle appears only once `admit` accepts its world parts
    /// (called with the obstacle's index and its world parts, e.g. "no arm collider within a
    /// margin"); until then it stays absent and is asked again at the next step. Obstacles
    /// already present are not asked.
    pub fn update_gated(
        &mut self,
        step: u32,
        dt_s: f64,
        mut admit: impl FnMut(usize, &[(parry3d::math::Pose, SharedShape)]) -> bool,
    ) {
        self.live.clear();
        for (i, ((spec, parts), appeared)) in self
            .specs
            .iter()
            .zip(&self.parts)
            .zip(self.appeared.iter_mut())
            .enumerate()
        {
            let moving = spec.move_steps.map_or(step, |m| step.min(m));
            let pose = spec.pose_at(f64::from(moving) * dt_s);
            let world: Vec<_> = parts
                .iter()
                .map(|(l, s)| (to_parry(&(pose * l)), s.clone()))
                .collect();
            if !*appeared && step >= spec.appear_step && admit(i, &world) {
                *appeared = true;
            }
            self.live.push((*appeared, world));
        }
    }

    /// Smallest distance (m) between any of `links` (placed at `link_poses`) and the given world
    /// parts; infinity when there are none.
    pub fn link_clearance(
        links: &[LinkShape],
        link_poses: &[parry3d::math::Pose],
        parts: &[(parry3d::math::Pose, SharedShape)],
    ) -> f64 {
        Self::nearest_link(links, link_poses, parts).map_or(f64::INFINITY, |n| n.0)
    }

    /// The smallest distance (m) from any link collider to any of `parts`, with the indices
    /// of that link and that part; `None` without links or parts.
    fn nearest_link(
        links: &[LinkShape],
        link_poses: &[parry3d::math::Pose],
        parts: &[(parry3d::math::Pose, SharedShape)],
    ) -> Option<(f64, usize, usize)> {
        let mut best: Option<(f64, usize, usize)> = None;
        for (k, (opose, oshape)) in parts.iter().enumerate() {
            use parry3d::query::PointQuery;
            let bb = oshape.compute_aabb(opose);
            for (i, (ls, lpose)) in links.iter().zip(link_poses).enumerate() {
                // A collider whose enclosing sphere is no nearer than the best pair so far
                // cannot be strictly nearer: skipping it leaves the answer as it was.
                let (c, r) = ls.bound;
                let centre = lpose.transform_point(parry3d::math::Vector::new(c[0], c[1], c[2]));
                let lower = f64::from(bb.distance_to_local_point(centre, true)) - f64::from(r);
                if best.is_some_and(|b| lower - BOUND_SLACK_M >= b.0) {
                    continue;
                }
                let d = parry3d::query::distance(lpose, &*ls.shape, opose, &**oshape)
                    .map(|d| d.distance as f64)
                    .unwrap_or(f64::INFINITY);
                if best.is_none_or(|b| d < b.0) {
                    best = Some((d, i, k));
                }
            }
        }
        best
    }

    /// World parts (parry pose, shape) of every obstacle present now.
    pub fn present_parts(&self) -> impl Iterator<Item = &(parry3d::math::Pose, SharedShape)> + '_ {
        self.live
            .iter()
            .filter(|(present, _)| *present)
            .flat_map(|(_, parts)| parts.iter())
    }

    /// Whether any obstacle is present now.
    pub fn any_present(&self) -> bool {
        self.live.iter().any(|(p, _)| *p)
    }

    /// Distance from `point` (m) to the nearest present obstacle surface, `None` when none is present.
    pub fn distance_to_point(&self, point: &Vector3<f64>) -> Option<f64> {
        self.nearest_point(point).map(|(d, _)| d)
    }

    /// Distance (m) from `point` to the nearest present obstacle surface and that surface point
    /// (m, world frame; `point` itself when inside), `None` when none is present.
    pub fn nearest_point(&self, point: &Vector3<f64>) -> Option<(f64, Vector3<f64>)> {
        let pt = parry3d::math::Vector::new(point.x as f32, point.y as f32, point.z as f32);
        let mut best: Option<(f64, Vector3<f64>)> = None;
        for (present, parts) in &self.live {
            if !present {
                continue;
            }
            for (pose, shape) in parts {
                let proj = shape.project_point(pose, pt, true);
                let q = Vector3::new(
                    f64::from(proj.point.x),
                    f64::from(proj.point.y),
                    f64::from(proj.point.z),
                );
                let d = if proj.is_inside {
                    0.0
                } else {
                    (q - point).norm()
                };
                if best.as_ref().is_none_or(|(b, _)| d < *b) {
                    best = Some((d, q));
                }
            }
        }
        best
    }

    /// Measures `d_obs`, contact and the minimum link clearance for link shapes placed at
    /// `link_poses` (one parry pose per entry of `links`); the nearest arm–obstacle point pair
    /// only `with_pair` (one more query, which only the clearance gradient needs).
    pub fn measure(
        &self,
        tcp: &Vector3<f64>,
        links: &[LinkShape],
        link_poses: &[parry3d::math::Pose],
        absent_distance_m: f64,
        with_pair: bool,
    ) -> Measurement {
        let present = self.live.iter().filter(|(p, _)| *p).count();
        let nearest = self.nearest_point(tcp);
        let d_obs = nearest.map_or(absent_distance_m, |(d, _)| d.min(absent_distance_m));
        // Beyond the sensing range the direction is unknown too.
        let obstacle_vec_m = match nearest {
            Some((d, q)) if d <= absent_distance_m => (q - tcp).into(),
            _ => [0.0; 3],
        };
        let mut nearest_link: Option<(f64, usize, &(parry3d::math::Pose, SharedShape))> = None;
        let mut nearest_parts: &[(parry3d::math::Pose, SharedShape)] = &[];
        for (_, parts) in self.live.iter().filter(|(present, _)| *present) {
            if let Some((d, i, k)) = Self::nearest_link(links, link_poses, parts) {
                if nearest_link.is_none_or(|b| d < b.0) {
                    nearest_link = Some((d, i, &parts[k]));
                    nearest_parts = parts;
                }
            }
        }
        let nearest_box_m = nearest_link
            .filter(|n| n.0 <= absent_distance_m)
            .map(|_| bounding_box(nearest_parts.iter().map(|(pose, shape)| (*pose, shape))));
        let min_link = nearest_link.map_or(f64::INFINITY, |n| n.0);
        let nearest_pair = nearest_link
            .filter(|n| with_pair && n.0 > 0.0 && n.0 <= absent_distance_m)
            .and_then(|(_, i, (opose, oshape))| {
                let far = absent_distance_m as f32 + 1.0;
                match parry3d::query::closest_points(
                    &link_poses[i],
                    &*links[i].shape,
                    opose,
                    &**oshape,
                    far,
                ) {
                    Ok(parry3d::query::ClosestPoints::WithinMargin(a, b)) => Some(ArmPair {
                        frame: links[i].frame,
                        arm_m: [a.x, a.y, a.z].map(f64::from),
                        obstacle_m: [b.x, b.y, b.z].map(f64::from),
                    }),
                    _ => None,
                }
            });
        Measurement {
            d_obs_m: d_obs,
            contact: min_link <= 0.0,
            clearance_m: if min_link.is_finite() {
                min_link
            } else {
                absent_distance_m
            },
            present,
            obstacle_vec_m,
            nearest_pair,
            nearest_box_m,
        }
    }
}

/// The axis-aligned box (min, max corners, m) around `parts` posed in one frame.
fn bounding_box<'a>(
    parts: impl IntoIterator<Item = (parry3d::math::Pose, &'a SharedShape)>,
) -> [[f64; 3]; 2] {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for (pose, shape) in parts {
        let bb = shape.compute_aabb(&pose);
        lo = [0, 1, 2].map(|i| lo[i].min(f64::from(bb.mins[i])));
        hi = [0, 1, 2].map(|i| hi[i].max(f64::from(bb.maxs[i])));
    }
    [lo, hi]
}
