//! A conservative sphere model of an arm's colliders: cheap lower bounds of the arm's clearance
//! from obstacles, and of how far the arm can move between two joint configurations.
//!
//! Every collider is enclosed by one bounding sphere and covered by a few smaller spheres (a
//! capsule or cylinder by spheres along its axis, a box by a grid, a ball by itself, a hull or
//! mesh by the cells of a grid it reaches), each sticking out of the shape by at most the
//! model's overshoot (a hull's or mesh's by more where its grid is capped). Spheres enclose the shape, so a
//! sphere's distance to an obstacle is never more than the shape's: a pose whose spheres keep a
//! margin keeps it exactly. [`SphereModel::clearance`] decides "clear by the margin" with the
//! bounding sphere against an obstacle part's bounding box first, the covering spheres next and
//! parry's exact distance only for the pairs the spheres cannot clear, so its decision is the
//! exact one and most pairs never reach GJK.

use nalgebra::{Isometry3, Point3, Vector3};
use parry3d::shape::SharedShape;

use super::robot::{to_parry, RobotModel};

/// Slack (m) that absorbs parry's f32 rounding: a pair is cleared by a bound only when the
/// bound exceeds the margin by this much.
const SLACK_M: f64 = 1e-5;

/// Most cells along one axis of a hull's or mesh's sphere grid: the grid is a filter in front
/// of the exact distance, so a coarse one costs only exact queries, never a wrong answer.
const GRID_CELLS_MAX: usize = 6;

#[derive(Debug, Clone, Copy)]
struct Sphere {
    /// Centre in the collider's chain frame (m).
    centre: Vector3<f64>,
    /// Radius (m).
    radius: f64,
}

#[derive(Debug, Clone)]
struct ColliderSpheres {
    frame: usize,
    bound: Sphere,
    cover: Vec<Sphere>,
    /// The farthest any point of the collider can be from the axis of any joint that moves it
    /// (m), in any configuration: the chain's link offsets from the first joint on, plus the
    /// bound.
    reach_max: f64,
}

/// An obstacle part with its world bounding box, as [`SphereModel::clearance`] reads it.
#[derive(Clone)]
pub struct Part {
    pose: parry3d::math::Pose,
    shape: SharedShape,
    lo: [f64; 3],
    hi: [f64; 3],
}

impl Part {
    /// The part `shape` at world pose `pose`.
    pub fn new(pose: parry3d::math::Pose, shape: SharedShape) -> Self {
        let bb = shape.compute_aabb(&pose);
        Self {
            pose,
            shape,
            lo: [0, 1, 2].map(|i| f64::from(bb.mins[i])),
            hi: [0, 1, 2].map(|i| f64::from(bb.maxs[i])),
        }
    }

    /// Distance (m) from `c` to the part's bounding box (0 inside): never more than to the part.
    fn box_distance(&self, c: &Vector3<f64>) -> f64 {
        let mut s = 0.0;
        for i in 0..3 {
            let d = (self.lo[i] - c[i]).max(c[i] - self.hi[i]).max(0.0);
            s += d * d;
        }
        s.sqrt()
    }

    /// Exact distance (m) from `c` to the part (0 inside).
    fn distance(&self, c: &Vector3<f64>) -> f64 {
        let pt = parry3d::math::Vector::new(c.x as f32, c.y as f32, c.z as f32);
        f64::from(self.shape.distance_to_point(&self.pose, pt, true))
    }
}

/// The spheres of every collider of one robot (see the module docs).
#[derive(Debug, Clone)]
pub struct SphereModel {
    colliders: Vec<ColliderSpheres>,
}

/// Spheres of radius `r + overshoot` centred along a segment of `length` (m) that cover a tube
/// of radius `r` around it: `(offsets along the segment from its start, sphere radius)`.
fn along(length: f64, r: f64, overshoot: f64, capped: bool) -> (Vec<f64>, f64) {
    let big = r + overshoot;
    // Each sphere covers the tube over half a spacing on either side of its centre.
    let half = (big * big - r * r).sqrt().max(1e-6);
    if capped {
        // Capsule: the end caps are the end spheres, centres on both ends.
        let n = (length / (2.0 * half)).ceil().max(0.0) as usize + 1;
        let step = if n > 1 { length / (n - 1) as f64 } else { 0.0 };
        ((0..n).map(|k| k as f64 * step).collect(), big)
    } else {
        // Cylinder: slabs of thickness ≤ 2·half, a sphere at each slab's centre.
        let n = (length / (2.0 * half)).ceil().max(1.0) as usize;
        let slab = length / n as f64;
        let big = (r * r + (slab / 2.0).powi(2)).sqrt();
        ((0..n).map(|k| (k as f64 + 0.5) * slab).collect(), big)
    }
}

/// Spheres (centres and radii in the shape's own frame) that cover `shape` and stick out of it
/// by about `overshoot` (m) at most; a shape of another kind gets its bounding sphere.
fn cover(shape: &SharedShape, overshoot: f64) -> Vec<Sphere> {
    let s = |c: Vector3<f64>, radius: f64| Sphere { centre: c, radius };
    if let Some(b) = shape.as_ball() {
        return vec![s(Vector3::zeros(), f64::from(b.radius))];
    }
    if let Some(c) = shape.as_capsule() {
        let (a, b) = (c.segment.a, c.segment.b);
        let (a, b) = (
            Vector3::new(a.x, a.y, a.z).cast::<f64>(),
            Vector3::new(b.x, b.y, b.z).cast::<f64>(),
        );
        let len = (b - a).norm();
        let dir = if len > 0.0 { (b - a) / len } else { b - a };
        let (at, r) = along(len, f64::from(c.radius), overshoot, true);
        return at.into_iter().map(|t| s(a + dir * t, r)).collect();
    }
    if let Some(c) = shape.as_cylinder() {
        let h = f64::from(c.half_height);
        let (at, r) = along(2.0 * h, f64::from(c.radius), overshoot, false);
        return at
            .into_iter()
            .map(|t| s(Vector3::new(0.0, t - h, 0.0), r))
            .collect();
    }
    if let Some(b) = shape.as_cuboid() {
        let h = Vector3::new(b.half_extents.x, b.half_extents.y, b.half_extents.z).cast::<f64>();
        // Cubic-ish cells of half-size a: a cell's sphere sticks out of a face by
        // a·(√3 − 1) at most.
        let a = overshoot / (3f64.sqrt() - 1.0);
        let n = h.map(|hi| (hi / a).ceil().max(1.0) as usize);
        let cell = Vector3::new(h.x / n.x as f64, h.y / n.y as f64, h.z / n.z as f64);
        let r = cell.norm();
        let mut out = Vec::with_capacity(n.x * n.y * n.z);
        for i in 0..n.x {
            for j in 0..n.y {
                for k in 0..n.z {
                    let c = Vector3::new(
                        -h.x + cell.x * (2 * i + 1) as f64,
                        -h.y + cell.y * (2 * j + 1) as f64,
                        -h.z + cell.z * (2 * k + 1) as f64,
                    );
                    out.push(s(c, r));
                }
            }
        }
        return out;
    }
    grid_cover(shape, overshoot)
}

/// Spheres over the cells of `shape`'s bounding box that the shape may reach (a hull, a mesh):
/// cells about `overshoot` (m) across, at most [`GRID_CELLS_MAX`] per axis.
fn grid_cover(shape: &SharedShape, overshoot: f64) -> Vec<Sphere> {
    let bb = shape.compute_local_aabb();
    let lo = Vector3::new(bb.mins.x, bb.mins.y, bb.mins.z).cast::<f64>();
    let h = (Vector3::new(bb.maxs.x, bb.maxs.y, bb.maxs.z).cast::<f64>() - lo) / 2.0;
    let a = overshoot / (3f64.sqrt() - 1.0);
    let n = h.map(|hi| ((hi / a).ceil() as usize).clamp(1, GRID_CELLS_MAX));
    let cell = Vector3::new(h.x / n.x as f64, h.y / n.y as f64, h.z / n.z as f64);
    let r = cell.norm();
    let mut out = Vec::new();
    for i in 0..n.x {
        for j in 0..n.y {
            for k in 0..n.z {
                let c = lo
                    + Vector3::new(
                        cell.x * (2 * i + 1) as f64,
                        cell.y * (2 * j + 1) as f64,
                        cell.z * (2 * k + 1) as f64,
                    );
                let p = parry3d::math::Vector::new(c.x as f32, c.y as f32, c.z as f32);
                // A cell the shape does not reach needs no sphere: every point of the shape
                // lies in a kept cell, and a cell's sphere encloses the cell.
                if f64::from(shape.distance_to_local_point(p, true)) <= r {
                    out.push(Sphere {
                        centre: c,
                        radius: r,
                    });
                }
            }
        }
    }
    out
}

impl SphereModel {
    /// The sphere model of `model`'s colliders, the covering spheres sticking out of their shapes
    /// by at most `overshoot_m` (m; smaller is tighter and has more spheres).
    pub fn new(model: &RobotModel, overshoot_m: f64) -> Self {
        let offsets: Vec<f64> = model
            .joints
            .iter()
            .map(|j| j.origin.translation.vector.norm())
            .collect();
        let colliders = model
            .shapes
            .iter()
            .map(|ls| {
                let cover: Vec<Sphere> = cover(&ls.shape, overshoot_m.max(1e-4))
                    .into_iter()
                    .map(|s| Sphere {
                        centre: (ls.local * Point3::from(s.centre)).coords,
                        radius: s.radius,
                    })
                    .collect();
                let bs = ls.shape.compute_local_bounding_sphere();
                let c = bs.center();
                let centre =
                    (ls.local * Point3::new(f64::from(c.x), f64::from(c.y), f64::from(c.z))).coords;
                let bound = Sphere {
                    centre,
                    radius: f64::from(bs.radius()),
                };
                // Joint j's axis passes through frame j + 1's origin; joint 0's is the
                // farthest from the collider along the chain.
                let reach_max = if ls.frame == 0 {
                    0.0
                } else {
                    offsets[1..ls.frame].iter().sum::<f64>() + bound.centre.norm() + bound.radius
                };
                ColliderSpheres {
                    frame: ls.frame,
                    bound,
                    cover,
                    reach_max,
                }
            })
            .collect();
        Self { colliders }
    }

    /// Number of covering spheres, all colliders together.
    pub fn spheres(&self) -> usize {
        self.colliders.iter().map(|c| c.cover.len()).sum()
    }

    /// A lower bound of the arm's clearance (m) from `parts` with the arm's chain frames at
    /// `frames` ([`RobotModel::frames`]), when every collider keeps at least `margin_m` (and
    /// does not touch); `None` otherwise. The decision is parry's exact one (the bound is exact
    /// for the pairs the spheres could not clear); infinity without parts.
    pub fn clearance(
        &self,
        model: &RobotModel,
        frames: &[Isometry3<f64>],
        parts: &[Part],
        margin_m: f64,
        exact: bool,
    ) -> Option<f64> {
        let clear = margin_m + SLACK_M;
        let mut lower = f64::INFINITY;
        for (ci, col) in self.colliders.iter().enumerate() {
            let f = &frames[col.frame];
            let centre = (f * Point3::from(col.bound.centre)).coords;
            for part in parts {
                let bound = part.box_distance(&centre) - col.bound.radius;
                if bound >= clear {
                    lower = lower.min(bound);
                    continue;
                }
                let mut spheres = f64::INFINITY;
                for s in &col.cover {
                    let c = (f * Point3::from(s.centre)).coords;
                    let mut d = part.box_distance(&c) - s.radius;
                    if d < clear {
                        d = part.distance(&c) - s.radius;
                    }
                    spheres = spheres.min(d);
                    if spheres < clear {
                        break;
                    }
                }
                if spheres >= clear {
                    lower = lower.min(spheres);
                    continue;
                }
                if !exact {
                    return None;
                }
                let ls = &model.shapes[ci];
                let pose = to_parry(&(f * ls.local));
                let d = parry3d::query::distance(&pose, &*ls.shape, &part.pose, &*part.shape)
                    .map_or(f64::NEG_INFINITY, |d| f64::from(d.distance));
                if d <= 0.0 || d < margin_m {
                    return None;
                }
                lower = lower.min(d);
            }
        }
        Some(lower)
    }

    /// An upper bound (m) of how far any point of the arm travels from its place at `q0` (or
    /// at `q1`) while the joints move on the straight line from `q0` to `q1` (rad), the largest
    /// over the colliders. For a collider whose bounding sphere has centre x and radius R and
    /// whose joints turn S = Σⱼ |Δqⱼ| in all: |ẍ| ≤ 2·S²·r (r the farthest reach from those
    /// joints' axes), so the centre strays from its chord by at most S²·r/4; the collider turns
    /// by at most S. A point's distances from its two ends then sum to at most
    /// |Δx| + S·R + S²·r/2. Half the sum of the clearances at both ends minus this bound is then a
    /// lower bound of the clearance all the way.
    /// `f0` and `f1` are the chain frames at `q0` and `q1` ([`RobotModel::frames`]).
    pub fn motion_bound(
        &self,
        f0: &[Isometry3<f64>],
        f1: &[Isometry3<f64>],
        q0: &[f64],
        q1: &[f64],
    ) -> f64 {
        self.colliders
            .iter()
            .map(|c| {
                let turn: f64 = q0
                    .iter()
                    .zip(q1)
                    .take(c.frame)
                    .map(|(a, b)| (b - a).abs())
                    .sum();
                let x0 = f0[c.frame] * Point3::from(c.bound.centre);
                let x1 = f1[c.frame] * Point3::from(c.bound.centre);
                (x1 - x0).norm() + turn * c.bound.radius + turn * turn * c.reach_max / 2.0
            })
            .fold(0.0, f64::max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn robot() -> RobotModel {
        let urdf = super::super::builtin_robot("rv12sdl").expect("built-in robot");
        RobotModel::from_urdf_str(urdf, "tcp", std::path::Path::new("rv12sdl.urdf"))
            .expect("robot parses")
    }

    fn random_q(model: &RobotModel, rng: &mut impl Rng) -> Vec<f64> {
        model
            .joints
            .iter()
            .map(|j| rng.random_range(j.lower.max(-2.5)..=j.upper.min(2.5)))
            .collect()
    }

    #[test]
    fn every_shapes_covering_spheres_enclose_its_surface_and_overshoot_little() {
        let shapes = [
            SharedShape::cuboid(0.15, 0.13, 0.12),
            SharedShape::cylinder(0.11, 0.16),
            SharedShape::capsule_z(0.2825, 0.085),
            SharedShape::ball(0.05),
        ];
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for shape in &shapes {
            let spheres = cover(shape, 0.02);
            let bb = shape.compute_local_aabb();
            for _ in 0..4000 {
                // A point of the shape: project a random point of its box onto it.
                let p = parry3d::math::Vector::new(
                    rng.random_range(bb.mins.x..=bb.maxs.x),
                    rng.random_range(bb.mins.y..=bb.maxs.y),
                    rng.random_range(bb.mins.z..=bb.maxs.z),
                );
                let on = shape
                    .project_local_point(p, true)
                    .point
                    .to_array()
                    .map(f64::from);
                let v = Vector3::from(on);
                let inside = spheres
                    .iter()
                    .any(|s| (v - s.centre).norm() <= s.radius + 1e-6);
                assert!(inside, "{v:?} of {:?} is in no sphere", shape.shape_type());
            }
            // Round surfaces and box faces: no sphere sticks out by more than the overshoot
            // (a cylinder's flat ends are covered by spheres as wide as the cylinder; a ball is its
            // own sphere).
            if shape.as_cylinder().is_none() && shape.as_ball().is_none() {
                for s in &spheres {
                    let c = parry3d::math::Vector::new(
                        s.centre.x as f32,
                        s.centre.y as f32,
                        s.centre.z as f32,
                    );
                    let depth = f64::from(shape.project_local_point(c, false).point.distance(c));
                    assert!(s.radius - depth <= 0.02 + 1e-6, "{s:?} sticks out");
                }
            }
        }
    }

    #[test]
    fn the_sphere_decision_equals_the_exact_one_and_its_bound_never_exceeds_the_clearance() {
        let model = robot();
        let spheres = SphereModel::new(&model, 0.02);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        let obstacle = SharedShape::cuboid(0.1, 0.15, 0.2);
        let (mut frames, mut clear, mut blocked) = (Vec::new(), 0, 0);
        for _ in 0..3000 {
            let q = random_q(&model, &mut rng);
            let at = parry3d::math::Vector::new(
                rng.random_range(0.2..0.9),
                rng.random_range(-0.6..0.6),
                rng.random_range(0.0..1.2),
            );
            let part = Part::new(parry3d::math::Pose::from_translation(at), obstacle.clone());
            let margin = 0.02;
            model.frames(&q, &mut frames);
            let exact = model
                .shapes
                .iter()
                .map(|s| {
                    let pose = to_parry(&(frames[s.frame] * s.local));
                    parry3d::query::distance(&pose, &*s.shape, &part.pose, &*part.shape)
                        .map_or(f64::NEG_INFINITY, |d| f64::from(d.distance))
                })
                .fold(f64::INFINITY, f64::min);
            let got = spheres.clearance(&model, &frames, &[part], margin, true);
            assert_eq!(
                got.is_some(),
                exact > 0.0 && exact >= margin,
                "exact {exact}"
            );
            if let Some(lower) = got {
                assert!(
                    lower <= exact + 1e-6,
                    "bound {lower} above clearance {exact}"
                );
                clear += 1;
            } else {
                blocked += 1;
            }
        }
        assert!(
            clear > 200 && blocked > 200,
            "{clear} clear, {blocked} blocked"
        );
    }

    #[test]
    fn on_the_joint_line_every_point_keeps_within_the_motion_bound_of_its_two_ends() {
        let model = robot();
        let spheres = SphereModel::new(&model, 0.02);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut f = Vec::new();
        let mut tightest = f64::INFINITY;
        for _ in 0..300 {
            let q0 = random_q(&model, &mut rng);
            let q1: Vec<f64> = q0.iter().map(|q| q + rng.random_range(-0.2..0.2)).collect();
            let (mut f0, mut f1) = (Vec::new(), Vec::new());
            model.frames(&q0, &mut f0);
            model.frames(&q1, &mut f1);
            let bound = spheres.motion_bound(&f0, &f1, &q0, &q1);
            let points: Vec<(usize, Point3<f64>)> = model
                .shapes
                .iter()
                .enumerate()
                .flat_map(|(i, s)| {
                    let bb = s.shape.compute_local_aabb();
                    (0..20)
                        .map(|_| {
                            let p = parry3d::math::Vector::new(
                                rng.random_range(bb.mins.x..=bb.maxs.x),
                                rng.random_range(bb.mins.y..=bb.maxs.y),
                                rng.random_range(bb.mins.z..=bb.maxs.z),
                            );
                            let on = s.shape.project_local_point(p, true).point;
                            let on = Point3::new(f64::from(on.x), f64::from(on.y), f64::from(on.z));
                            (i, s.local * on)
                        })
                        .collect::<Vec<_>>()
                })
                .collect();
            let at = |t: f64, f: &mut Vec<Isometry3<f64>>| {
                let q: Vec<f64> = q0.iter().zip(&q1).map(|(a, b)| a + (b - a) * t).collect();
                model.frames(&q, f);
                points
                    .iter()
                    .map(|(i, p)| f[model.shapes[*i].frame] * p)
                    .collect::<Vec<_>>()
            };
            let (start, end) = (at(0.0, &mut f), at(1.0, &mut f));
            let mut worst = 0.0f64;
            for k in 1..20 {
                let mid = at(f64::from(k) / 20.0, &mut f);
                for ((a, m), b) in start.iter().zip(&mid).zip(&end) {
                    // What the clearance argument needs: the two ends' distances sum within it.
                    worst = worst.max((m - a).norm() + (m - b).norm());
                }
            }
            assert!(worst <= bound + 1e-9, "moved {worst} m, bound {bound} m");
            tightest = tightest.min(bound / worst.max(1e-9));
        }
        // Conservative, not vacuous: somewhere within 1.5x of the motion.
        assert!(tightest < 1.5, "bound at least {tightest} times the motion");
    }
}
