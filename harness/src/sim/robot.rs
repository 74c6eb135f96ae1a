//! The arm as data: a serial chain read from a URDF, forward kinematics, the geometric
//! Jacobian and damped-least-squares inverse kinematics with joint limits.
//!
//! All quantities are SI (m, rad, rad/s) in the robot base frame (x forward, z up). Kinematics
//! run in `f64`; collision shapes are handed to parry in `f32` at the boundary.

use nalgebra::{Isometry3, Matrix6, Translation3, Unit, UnitQuaternion, Vector3, Vector6};
use parry3d::shape::SharedShape;
use rapier3d_urdf::urdf_rs;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::mesh::{self, MeshOptions};

/// Errors raised while loading a robot description.
#[derive(Debug, thiserror::Error)]
pub enum RobotError {
    /// The URDF file could not be read.
    #[error("robot file {path}: cannot read: {source}")]
    Io {
        /// File path.
        path: PathBuf,
        /// Underlying error.
        source: std::io::Error,
    },
    /// The URDF is malformed or describes something this simulator does not support.
    #[error("robot file {path}: {what}")]
    Invalid {
        /// File path (or `<inline>`).
        path: PathBuf,
        /// What is wrong, naming the element.
        what: String,
    },
}

/// One actuated revolute joint of the chain.
#[derive(Debug, Clone)]
pub struct JointSpec {
    /// URDF joint name.
    pub name: String,
    /// Pose of the joint frame in the previous chain frame (at q = 0).
    pub origin: Isometry3<f64>,
    /// Rotation axis in the joint frame (unit).
    pub axis: Unit<Vector3<f64>>,
    /// Lower position limit (rad).
    pub lower: f64,
    /// Upper position limit (rad).
    pub upper: f64,
    /// Speed limit (rad/s); `f64::INFINITY` when the URDF gives none.
    pub max_velocity: f64,
    /// Effort limit from the URDF (N·m), used to size physics motors.
    pub effort: f64,
}

/// A convex collision proxy rigidly attached to one chain frame.
#[derive(Clone)]
pub struct LinkShape {
    /// URDF link name.
    pub link: String,
    /// Index of the chain frame it moves with (0 = base, k = after joint k).
    pub frame: usize,
    /// Pose of the shape in that frame (parry's convention: cylinders along local y).
    pub local: Isometry3<f64>,
    /// The parry shape (f32, metres).
    pub shape: SharedShape,
    /// A sphere enclosing the shape, in the shape's own frame: centre and radius (m), the cheap
    /// lower bound that lets a distance query skip a collider far from an obstacle.
    pub bound: ([f32; 3], f32),
}

impl std::fmt::Debug for LinkShape {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LinkShape")
            .field("link", &self.link)
            .field("frame", &self.frame)
            .finish()
    }
}

/// A serial arm: revolute joints from the URDF root to the tool-centre-point link.
#[derive(Debug, Clone)]
pub struct RobotModel {
    /// Robot name from the URDF.
    pub name: String,
    /// Actuated joints, base to tip.
    pub joints: Vec<JointSpec>,
    /// Pose of the TCP in the last chain frame.
    pub tool: Isometry3<f64>,
    /// Collision proxies of every link.
    pub shapes: Vec<LinkShape>,
    /// Name of the link used as TCP.
    pub tcp_link: String,
    /// Where every placed link sits: its chain frame (0 = base, k = after joint k) and its
    /// pose in that frame (m), by URDF link name.
    pub link_frames: std::collections::BTreeMap<String, (usize, Isometry3<f64>)>,
    /// Joints off the base-to-TCP chain (grippers, other branches) and the values they are held
    /// at (rad or m), mimic joints included, by URDF joint name.
    pub held_joints: std::collections::BTreeMap<String, f64>,
    /// Collider pairs (indices into `shapes`) checked for self-collision; empty until
    /// [`Self::set_self_collision_pairs`] chose them.
    pub self_pairs: Vec<[usize; 2]>,
    /// Link pairs left out of the self-collision check, and why.
    pub self_excluded: Vec<ExcludedPair>,
    /// The parsed URDF with every held joint turned fixed at its value, so the physics backend
    /// builds its multibody from the same arm.
    pub urdf: urdf_rs::Robot,
}

/// A pair of links the self-collision check leaves out.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct ExcludedPair {
    /// The two URDF link names.
    pub links: [String; 2],
    /// `adjacent` (rigidly joined, or one joint apart) or `touching_at_home`.
    pub reason: String,
}

/// How a robot description is read beyond its own text: its meshes and its held joints.
#[derive(Debug, Clone, Default)]
pub struct LoadOptions {
    /// Where collision meshes are found and which shapes they become.
    pub meshes: MeshOptions,
    /// Values (rad for revolute, m for prismatic joints) of joints off the base-to-TCP chain;
    /// a joint not named is held at 0, or at its nearer limit when 0 is outside its limits.
    pub hold_joints: std::collections::BTreeMap<String, f64>,
}

/// A joint's unit axis and a point on it (m), base frame.
type JointAxis = (Vector3<f64>, Vector3<f64>);

/// Options of the inverse-kinematics solver.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IkOptions {
    /// Maximum Gauss-Newton iterations per solve.
    pub max_iters: usize,
    /// Position tolerance (m).
    pub tol_pos_m: f64,
    /// Orientation tolerance (rad).
    pub tol_rot_rad: f64,
    /// Damping λ of the least-squares step (m); larger is more robust near singularities.
    pub damping: f64,
    /// Weight of the orientation error relative to position (m/rad).
    pub rot_weight_m: f64,
    /// Extra starts (from the home pose and perturbations of it) when a warm start fails.
    pub restarts: usize,
}

impl Default for IkOptions {
    fn default() -> Self {
        Self {
            max_iters: 60,
            tol_pos_m: 1e-6,
            tol_rot_rad: 1e-5,
            damping: 1e-3,
            rot_weight_m: 0.3,
            restarts: 4,
        }
    }
}

/// Outcome of an IK solve.
#[derive(Debug, Clone)]
pub struct IkSolution {
    /// Joint angles (rad), within limits.
    pub q: Vec<f64>,
    /// Remaining position error (m).
    pub pos_err_m: f64,
    /// Remaining orientation error (rad).
    pub rot_err_rad: f64,
    /// Iterations used, all starts included.
    pub iters: usize,
    /// Whether both tolerances were met.
    pub converged: bool,
}

fn vec3(v: &urdf_rs::Vec3) -> Vector3<f64> {
    Vector3::new(v[0], v[1], v[2])
}

fn urdf_pose(p: &urdf_rs::Pose) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(vec3(&p.xyz)),
        UnitQuaternion::from_euler_angles(p.rpy[0], p.rpy[1], p.rpy[2]),
    )
}

/// Converts an nalgebra pose into parry's glam pose (f32).
pub fn to_parry(p: &Isometry3<f64>) -> parry3d::math::Pose {
    let t = p.translation.vector;
    let q = p.rotation.quaternion();
    parry3d::math::Pose::from_parts(
        parry3d::math::Vector::new(t.x as f32, t.y as f32, t.z as f32),
        parry3d::math::Rotation::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32)
            .normalize(),
    )
}

impl RobotModel {
    /// Loads a URDF file; `tcp_link` names the tool-centre-point link.
    pub fn from_urdf_file(path: &Path, tcp_link: &str) -> Result<Self, RobotError> {
        Self::load(path, tcp_link, &LoadOptions::default())
    }

    /// Loads a URDF file with its meshes (relative paths and `package://` URIs resolved from the
    /// file's folder and `opt`) and its joints off the chain held as `opt` says.
    pub fn load(path: &Path, tcp_link: &str, opt: &LoadOptions) -> Result<Self, RobotError> {
        let text = std::fs::read_to_string(path).map_err(|source| RobotError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_urdf_str_with(&text, tcp_link, path, opt)
    }

    /// Parses URDF text; `origin` is only used in error messages.
    pub fn from_urdf_str(text: &str, tcp_link: &str, origin: &Path) -> Result<Self, RobotError> {
        Self::from_urdf_str_with(text, tcp_link, origin, &LoadOptions::default())
    }

    /// Parses URDF text as if read from `origin` (named in errors; meshes are found from its
    /// folder), with `opt`'s meshes and held joints.
    pub fn from_urdf_str_with(
        text: &str,
        tcp_link: &str,
        origin: &Path,
        opt: &LoadOptions,
    ) -> Result<Self, RobotError> {
        let invalid = |what: String| RobotError::Invalid {
            path: origin.to_path_buf(),
            what,
        };
        let urdf =
            urdf_rs::read_from_string(text).map_err(|e| invalid(format!("malformed URDF: {e}")))?;
        if urdf.links.iter().all(|l| l.name != tcp_link) {
            return Err(invalid(format!(
                "robot.tcp_link: expected the name of a link, found {tcp_link:?} (links: {})",
                urdf.links
                    .iter()
                    .map(|l| l.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            )));
        }
        let (root, path) = chain_to(&urdf, tcp_link, &invalid)?;
        // Link placement: (chain frame, offset in frame), starting at the root.
        let mut place: Placement = std::collections::HashMap::new();
        place.insert(root, (0, Isometry3::identity()));
        let mut joints = Vec::new();
        for &ji in &path {
            let j = &urdf.joints[ji];
            let (frame, off) = place[&j.parent.link];
            let origin = off * urdf_pose(&j.origin);
            match j.joint_type {
                urdf_rs::JointType::Fixed => {
                    place.insert(j.child.link.clone(), (frame, origin));
                }
                urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => {
                    joints.push(chain_joint(j, origin, &invalid)?);
                    place.insert(j.child.link.clone(), (joints.len(), Isometry3::identity()));
                }
                ref other => {
                    return Err(invalid(format!(
                        "joint {:?}: type {other:?} is not supported on the base-to-TCP chain \
                         (revolute, continuous, fixed; a prismatic joint may sit off the chain, \
                         held)",
                        j.name
                    )))
                }
            }
        }
        if joints.is_empty() {
            return Err(invalid("the chain to the TCP has no revolute joint".into()));
        }
        let (last, tool) = place[tcp_link];
        if last != joints.len() {
            return Err(invalid("internal: TCP not after the last joint".into()));
        }
        let held = held_values(&urdf, &path, &opt.hold_joints, &invalid)?;
        place_branches(&urdf, &mut place, &held);
        let shapes = link_shapes(&urdf, &place, origin, opt, &invalid)?;
        let urdf = with_held_joints_fixed(urdf, &held);
        Ok(Self {
            name: urdf.name.clone(),
            joints,
            tool,
            shapes,
            tcp_link: tcp_link.to_string(),
            link_frames: place.into_iter().collect(),
            held_joints: held,
            self_pairs: Vec::new(),
            self_excluded: Vec::new(),
            urdf,
        })
    }

    /// Chooses the collider pairs checked for self-collision: every pair of colliders on
    /// different links but those rigidly joined or one joint apart (they touch by construction)
    /// and those already touching at `home` (rad), which the arm could never leave; the pairs
    /// left out are listed, per link pair, in `self_excluded`.
    pub fn set_self_collision_pairs(&mut self, home: &[f64]) {
        let mut frames = Vec::new();
        self.frames(home, &mut frames);
        let poses: Vec<parry3d::math::Pose> = self
            .shapes
            .iter()
            .map(|s| to_parry(&(frames[s.frame] * s.local)))
            .collect();
        let (mut pairs, mut excluded) = (Vec::new(), Vec::<ExcludedPair>::new());
        for i in 0..self.shapes.len() {
            for j in i + 1..self.shapes.len() {
                let (a, b) = (&self.shapes[i], &self.shapes[j]);
                if a.link == b.link {
                    continue;
                }
                let reason = if a.frame.abs_diff(b.frame) <= 1 {
                    Some("adjacent")
                } else if parry3d::query::intersection_test(
                    &poses[i], &*a.shape, &poses[j], &*b.shape,
                )
                .map_or(true, |t| t.intersecting)
                {
                    Some("touching_at_home")
                } else {
                    None
                };
                match reason {
                    None => pairs.push([i, j]),
                    Some(r) => {
                        let links = [a.link.clone(), b.link.clone()];
                        if !excluded.iter().any(|e| e.links == links) {
                            excluded.push(ExcludedPair {
                                links,
                                reason: r.into(),
                            });
                        }
                    }
                }
            }
        }
        // A link pair is checked only if none of its collider pairs had to be left out.
        pairs.retain(|[i, j]| {
            let links = [self.shapes[*i].link.clone(), self.shapes[*j].link.clone()];
            !excluded.iter().any(|e| e.links == links)
        });
        self.self_pairs = pairs;
        self.self_excluded = excluded;
    }

    /// The first checked collider pair (indices into `shapes`) that touches with the
    /// colliders at world poses `poses` (same order as `shapes`), if any.
    pub fn self_contact(&self, poses: &[parry3d::math::Pose]) -> Option<[usize; 2]> {
        self.self_pairs.iter().copied().find(|&[i, j]| {
            let (a, b) = (&self.shapes[i], &self.shapes[j]);
            let (ca, cb) = (
                poses[i].transform_point(parry3d::math::Vector::from(a.bound.0)),
                poses[j].transform_point(parry3d::math::Vector::from(b.bound.0)),
            );
            // Enclosing spheres apart: the shapes are apart.
            if ca.distance(cb) > a.bound.1 + b.bound.1 {
                return false;
            }
            parry3d::query::intersection_test(&poses[i], &*a.shape, &poses[j], &*b.shape)
                .is_ok_and(|t| t.intersecting)
        })
    }

    /// Number of actuated joints.
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// Poses of all chain frames (index 0 = base) for joint angles `q` (rad); `out` is resized.
    pub fn frames(&self, q: &[f64], out: &mut Vec<Isometry3<f64>>) {
        out.clear();
        let mut t = Isometry3::identity();
        out.push(t);
        for (j, &qi) in self.joints.iter().zip(q) {
            t = t * j.origin * UnitQuaternion::from_axis_angle(&j.axis, qi);
            out.push(t);
        }
    }

    /// TCP pose in the base frame for joint angles `q` (rad).
    pub fn fk(&self, q: &[f64]) -> Isometry3<f64> {
        let mut t = Isometry3::identity();
        for (j, &qi) in self.joints.iter().zip(q) {
            t = t * j.origin * UnitQuaternion::from_axis_angle(&j.axis, qi);
        }
        t * self.tool
    }

    /// Each joint's axis and origin (base frame) at joint angles `q`, and the TCP pose.
    fn axes(&self, q: &[f64]) -> (Vec<JointAxis>, Isometry3<f64>) {
        let mut axes = Vec::with_capacity(self.dof());
        let mut t = Isometry3::identity();
        for (j, &qi) in self.joints.iter().zip(q) {
            let jf = t * j.origin;
            axes.push((jf.rotation * j.axis.into_inner(), jf.translation.vector));
            t = jf * UnitQuaternion::from_axis_angle(&j.axis, qi);
        }
        (axes, t * self.tool)
    }

    /// Geometric Jacobian (rows: linear xyz, angular xyz) of the TCP and the TCP pose.
    pub fn jacobian(&self, q: &[f64]) -> (nalgebra::Matrix6xX<f64>, Isometry3<f64>) {
        let (axes, tcp) = self.axes(q);
        let p = tcp.translation.vector;
        let mut jac = nalgebra::Matrix6xX::zeros(axes.len());
        for (i, (z, o)) in axes.iter().enumerate() {
            let v = z.cross(&(p - o));
            jac.fixed_view_mut::<3, 1>(0, i).copy_from(&v);
            jac.fixed_view_mut::<3, 1>(3, i).copy_from(z);
        }
        (jac, tcp)
    }

    /// How the distance |a − b| from a point `a` (m) moving with chain frame `frame` (0 = base,
    /// k = after joint k) to a fixed point `b` (m) changes per metre of TCP motion at a fixed
    /// tool orientation, at joint angles `q`: the gradient ∂d/∂p (dimensionless, base frame).
    /// The joints follow a TCP step as the IK steps them, Δq = J⁺ [Δp; 0] with the damped
    /// pseudo-inverse J⁺ = Jᵀ (J Jᵀ + λ² I)⁻¹ (λ = `damping`, m), so Δd = uᵀ J_a Δq = g · Δp
    /// with u = (a − b)/|a − b| and J_a the point's Jacobian. Zeros when a = b.
    pub fn clearance_gradient(
        &self,
        q: &[f64],
        frame: usize,
        a: [f64; 3],
        b: [f64; 3],
        damping: f64,
    ) -> [f64; 3] {
        let (a, b) = (Vector3::from(a), Vector3::from(b));
        let d = (a - b).norm();
        if d < 1e-12 {
            return [0.0; 3];
        }
        let u = (a - b) / d;
        let (axes, tcp) = self.axes(q);
        let p = tcp.translation.vector;
        let mut jac = nalgebra::Matrix6xX::zeros(axes.len());
        // ∂d/∂q_i: only the joints before the point's frame move it.
        let mut w = nalgebra::DVector::zeros(axes.len());
        for (i, (z, o)) in axes.iter().enumerate() {
            jac.fixed_view_mut::<3, 1>(0, i)
                .copy_from(&z.cross(&(p - o)));
            jac.fixed_view_mut::<3, 1>(3, i).copy_from(z);
            if i < frame {
                w[i] = u.dot(&z.cross(&(a - o)));
            }
        }
        let jjt: Matrix6<f64> = &jac * jac.transpose() + Matrix6::identity() * damping.powi(2);
        let Some(chol) = jjt.cholesky() else {
            return [0.0; 3];
        };
        let y = chol.solve(&(&jac * w));
        [y[0], y[1], y[2]]
    }

    /// Clamps `q` into the joint limits, in place.
    pub fn clamp_to_limits(&self, q: &mut [f64]) {
        for (qi, j) in q.iter_mut().zip(&self.joints) {
            *qi = qi.clamp(j.lower, j.upper);
        }
    }

    /// Damped-least-squares IK for a full TCP pose, starting at `q0`, with joint limits
    /// enforced by clamping each iterate. Restarts from `home` (and perturbations of it) when the
    /// warm start does not converge.
    pub fn ik(
        &self,
        target: &Isometry3<f64>,
        q0: &[f64],
        home: &[f64],
        opt: &IkOptions,
    ) -> IkSolution {
        let mut best = self.ik_from(target, q0, opt);
        let mut iters = best.iters;
        let mut k = 0;
        while !best.converged && k < opt.restarts {
            let mut start = home.to_vec();
            // Deterministic perturbations: alternate signs, growing amplitude.
            for (i, s) in start.iter_mut().enumerate() {
                let sign = if (i + k) % 2 == 0 { 1.0 } else { -1.0 };
                *s += sign * 0.15 * k as f64;
            }
            let sol = self.ik_from(target, &start, opt);
            iters += sol.iters;
            if sol.pos_err_m + opt.rot_weight_m * sol.rot_err_rad
                < best.pos_err_m + opt.rot_weight_m * best.rot_err_rad
            {
                best = sol;
            }
            k += 1;
        }
        best.iters = iters;
        best
    }

    /// IK at a point: the TCP at `p_m` (m, base frame) with the tool orientation `tool`, from
    /// `q0` with [`Self::ik`]'s restarts from `home` (rad). The one way the episode generator,
    /// the backends, the reference arm and the planner pose the arm at a position.
    pub fn ik_at(
        &self,
        p_m: [f64; 3],
        tool: &UnitQuaternion<f64>,
        q0: &[f64],
        home: &[f64],
        opt: &IkOptions,
    ) -> IkSolution {
        let target = Isometry3::from_parts(Translation3::new(p_m[0], p_m[1], p_m[2]), *tool);
        self.ik(&target, q0, home, opt)
    }

    fn ik_from(&self, target: &Isometry3<f64>, q0: &[f64], opt: &IkOptions) -> IkSolution {
        let mut q = q0.to_vec();
        self.clamp_to_limits(&mut q);
        let w = opt.rot_weight_m;
        let mut err = (f64::INFINITY, f64::INFINITY);
        for it in 0..opt.max_iters {
            let (jac, tcp) = self.jacobian(&q);
            let ep = target.translation.vector - tcp.translation.vector;
            let er = (target.rotation * tcp.rotation.inverse()).scaled_axis();
            err = (ep.norm(), er.norm());
            if err.0 <= opt.tol_pos_m && err.1 <= opt.tol_rot_rad {
                return IkSolution {
                    q,
                    pos_err_m: err.0,
                    rot_err_rad: err.1,
                    iters: it,
                    converged: true,
                };
            }
            // Weighted task error e = [Δp; w·Δθ], J_w = diag(1, w)·J.
            let e = Vector6::new(ep.x, ep.y, ep.z, w * er.x, w * er.y, w * er.z);
            let mut jw = jac;
            for c in 0..jw.ncols() {
                for r in 3..6 {
                    jw[(r, c)] *= w;
                }
            }
            // Δq = Jᵀ (J Jᵀ + λ² I)⁻¹ e
            let jjt: Matrix6<f64> =
                &jw * jw.transpose() + Matrix6::identity() * opt.damping.powi(2);
            let Some(chol) = jjt.cholesky() else { break };
            let y = chol.solve(&e);
            let dq = jw.transpose() * y;
            for (qi, d) in q.iter_mut().zip(dq.iter()) {
                *qi += d.clamp(-0.5, 0.5);
            }
            self.clamp_to_limits(&mut q);
        }
        let tcp = self.fk(&q);
        let ep = (target.translation.vector - tcp.translation.vector).norm();
        let er = (target.rotation * tcp.rotation.inverse()).angle();
        let _ = err;
        IkSolution {
            q,
            pos_err_m: ep,
            rot_err_rad: er,
            iters: opt.max_iters,
            converged: ep <= opt.tol_pos_m && er <= opt.tol_rot_rad,
        }
    }
}

/// Where each placed link sits: (chain frame, offset in that frame).
type Placement = std::collections::HashMap<String, (usize, Isometry3<f64>)>;

/// The root link (the only one that is nobody's child) and the indices of the joints from it
/// to `tcp_link`, in order.
fn chain_to(
    urdf: &urdf_rs::Robot,
    tcp_link: &str,
    invalid: &dyn Fn(String) -> RobotError,
) -> Result<(String, Vec<usize>), RobotError> {
    let roots: Vec<&str> = urdf
        .links
        .iter()
        .map(|l| l.name.as_str())
        .filter(|n| urdf.joints.iter().all(|j| j.child.link != *n))
        .collect();
    let [root] = roots.as_slice() else {
        return Err(invalid(format!(
            "expected exactly one root link, found {roots:?}"
        )));
    };
    // Walk from the TCP up to the root to get the chain's joints.
    let mut path = Vec::new();
    let mut cur = tcp_link.to_string();
    while cur != *root {
        let j = urdf
            .joints
            .iter()
            .position(|j| j.child.link == cur)
            .ok_or_else(|| invalid(format!("link {cur:?} has no parent joint")))?;
        path.push(j);
        cur = urdf.joints[j].parent.link.clone();
        if path.len() > urdf.joints.len() {
            return Err(invalid("joint graph has a cycle".into()));
        }
    }
    path.reverse();
    Ok((root.to_string(), path))
}

/// The chain joint of the revolute or continuous URDF joint `j` at `origin` (in its parent's
/// chain frame); a continuous joint turns ±2π.
fn chain_joint(
    j: &urdf_rs::Joint,
    origin: Isometry3<f64>,
    invalid: &dyn Fn(String) -> RobotError,
) -> Result<JointSpec, RobotError> {
    let axis = vec3(&j.axis.xyz);
    let axis = Unit::try_new(axis, 1e-9)
        .ok_or_else(|| invalid(format!("joint {:?}: axis must be non-zero", j.name)))?;
    let (lower, upper) = if j.joint_type == urdf_rs::JointType::Continuous {
        (-std::f64::consts::TAU, std::f64::consts::TAU)
    } else {
        (j.limit.lower, j.limit.upper)
    };
    if lower.partial_cmp(&upper) != Some(std::cmp::Ordering::Less) {
        return Err(invalid(format!(
            "joint {:?}: limit.lower must be below limit.upper, found {lower} >= {upper}",
            j.name
        )));
    }
    let vmax = if j.limit.velocity > 0.0 {
        j.limit.velocity
    } else {
        f64::INFINITY
    };
    Ok(JointSpec {
        name: j.name.clone(),
        origin,
        axis,
        lower,
        upper,
        max_velocity: vmax,
        effort: j.limit.effort,
    })
}

/// The collision shapes of every placed link of `urdf` (`origin` is the URDF's file, from
/// whose folder its meshes are found).
fn link_shapes(
    urdf: &urdf_rs::Robot,
    place: &Placement,
    origin: &Path,
    opt: &LoadOptions,
    invalid: &dyn Fn(String) -> RobotError,
) -> Result<Vec<LinkShape>, RobotError> {
    let mut shapes = Vec::new();
    for link in &urdf.links {
        let Some(&(frame, off)) = place.get(&link.name) else {
            continue;
        };
        for c in &link.collision {
            let base = off * urdf_pose(&c.origin);
            for (shape, local) in collider(&c.geometry, base, &link.name, origin, opt, invalid)? {
                let bs = shape.compute_local_bounding_sphere();
                let c = bs.center();
                shapes.push(LinkShape {
                    link: link.name.clone(),
                    frame,
                    local,
                    bound: ([c.x, c.y, c.z], bs.radius()),
                    shape,
                });
            }
        }
    }
    Ok(shapes)
}

/// The motion of joint `j` at `value` (rad or m): a turn about, or a slide along, its axis.
fn joint_motion(j: &urdf_rs::Joint, value: f64) -> Isometry3<f64> {
    let axis = Unit::try_new(vec3(&j.axis.xyz), 1e-9).unwrap_or(Vector3::z_axis());
    match j.joint_type {
        urdf_rs::JointType::Prismatic => Isometry3::from_parts(
            Translation3::from(axis.into_inner() * value),
            UnitQuaternion::identity(),
        ),
        urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => Isometry3::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_axis_angle(&axis, value),
        ),
        _ => Isometry3::identity(),
    }
}

/// The value of every movable joint off the base-to-TCP chain (`chain` holds the chain's joint
/// indices): from `hold`, a mimic joint from its leader, any other at 0 or its nearer limit.
/// Every name in `hold` must be such a joint, and its value within the joint's limits.
fn held_values(
    urdf: &urdf_rs::Robot,
    chain: &[usize],
    hold: &BTreeMap<String, f64>,
    invalid: &dyn Fn(String) -> RobotError,
) -> Result<BTreeMap<String, f64>, RobotError> {
    use urdf_rs::JointType as T;
    let off_chain: Vec<&urdf_rs::Joint> = (0..urdf.joints.len())
        .filter(|i| !chain.contains(i))
        .map(|i| &urdf.joints[i])
        .filter(|j| j.joint_type != T::Fixed)
        .collect();
    if let Some(j) = off_chain
        .iter()
        .find(|j| !matches!(j.joint_type, T::Revolute | T::Continuous | T::Prismatic))
    {
        return Err(invalid(format!(
            "joint {:?}: a {:?} joint off the base-to-TCP chain cannot be held (revolute, \
             continuous or prismatic)",
            j.name, j.joint_type
        )));
    }
    let holdable: Vec<&str> = off_chain
        .iter()
        .filter(|j| j.mimic.is_none())
        .map(|j| j.name.as_str())
        .collect();
    for (name, &v) in hold {
        let Some(j) = urdf.joints.iter().find(|j| j.name == *name) else {
            return Err(invalid(format!(
                "robot.hold_joints: expected a joint off the base-to-TCP chain ({}), found \
                 unknown joint {name:?}",
                if holdable.is_empty() {
                    "this arm has none".to_string()
                } else {
                    holdable.join(", ")
                }
            )));
        };
        if !off_chain.iter().any(|o| o.name == *name) {
            return Err(invalid(format!(
                "robot.hold_joints.{name}: expected a movable joint off the base-to-TCP chain; \
                 {name:?} is {} (chain angles come from robot.home_deg)",
                if j.joint_type == T::Fixed {
                    "fixed"
                } else {
                    "on the chain"
                }
            )));
        }
        if let Some(m) = &j.mimic {
            return Err(invalid(format!(
                "robot.hold_joints.{name}: {name:?} mimics {:?}; hold that joint instead",
                m.joint
            )));
        }
        let unit = if j.joint_type == T::Prismatic {
            "m"
        } else {
            "rad"
        };
        let limited = j.joint_type != T::Continuous;
        if !v.is_finite() || (limited && !(j.limit.lower..=j.limit.upper).contains(&v)) {
            return Err(invalid(format!(
                "robot.hold_joints.{name}: expected a value within the joint's limits [{}, {}] \
                 ({unit}), found {v}",
                j.limit.lower, j.limit.upper
            )));
        }
    }
    let mut values = BTreeMap::new();
    for j in &off_chain {
        let v = held_value(urdf, j, chain, hold, 0, invalid)?;
        values.insert(j.name.clone(), v);
    }
    Ok(values)
}

/// The held value of off-chain joint `j` (see [`held_values`]); `depth` guards mimic cycles.
fn held_value(
    urdf: &urdf_rs::Robot,
    j: &urdf_rs::Joint,
    chain: &[usize],
    hold: &BTreeMap<String, f64>,
    depth: usize,
    invalid: &dyn Fn(String) -> RobotError,
) -> Result<f64, RobotError> {
    let Some(m) = &j.mimic else {
        if let Some(&v) = hold.get(&j.name) {
            return Ok(v);
        }
        return Ok(if j.joint_type == urdf_rs::JointType::Continuous {
            0.0
        } else {
            0f64.clamp(
                j.limit.lower.min(j.limit.upper),
                j.limit.upper.max(j.limit.lower),
            )
        });
    };
    let leader = urdf
        .joints
        .iter()
        .position(|l| l.name == m.joint)
        .ok_or_else(|| {
            invalid(format!(
                "joint {:?}: mimics unknown joint {:?}",
                j.name, m.joint
            ))
        })?;
    if chain.contains(&leader) {
        return Err(invalid(format!(
            "joint {:?}: mimics {:?}, a joint of the base-to-TCP chain, which is not supported \
             (a mimic joint off the chain must follow a held joint)",
            j.name, m.joint
        )));
    }
    if depth > urdf.joints.len() {
        return Err(invalid(format!(
            "joint {:?}: mimic joints form a cycle",
            j.name
        )));
    }
    let lead = held_value(urdf, &urdf.joints[leader], chain, hold, depth + 1, invalid)?;
    Ok(m.multiplier.unwrap_or(1.0) * lead + m.offset.unwrap_or(0.0))
}

/// Places the links off the base-to-TCP chain: fixed joints as they are, movable ones at their
/// `held` values.
fn place_branches(urdf: &urdf_rs::Robot, place: &mut Placement, held: &BTreeMap<String, f64>) {
    let mut changed = true;
    while changed {
        changed = false;
        for j in &urdf.joints {
            if place.contains_key(&j.child.link) {
                continue;
            }
            if let Some(&(frame, off)) = place.get(&j.parent.link) {
                let motion = held
                    .get(&j.name)
                    .map_or(Isometry3::identity(), |&v| joint_motion(j, v));
                place.insert(
                    j.child.link.clone(),
                    (frame, off * urdf_pose(&j.origin) * motion),
                );
                changed = true;
            }
        }
    }
}

/// `urdf` with every joint of `held` fixed at its value (its motion folded into its origin).
fn with_held_joints_fixed(
    mut urdf: urdf_rs::Robot,
    held: &BTreeMap<String, f64>,
) -> urdf_rs::Robot {
    for j in &mut urdf.joints {
        let Some(&v) = held.get(&j.name) else {
            continue;
        };
        let pose = urdf_pose(&j.origin) * joint_motion(j, v);
        let t = pose.translation.vector;
        let (r, p, y) = pose.rotation.euler_angles();
        j.origin = urdf_rs::Pose {
            xyz: urdf_rs::Vec3([t.x, t.y, t.z]),
            rpy: urdf_rs::Vec3([r, p, y]),
        };
        j.joint_type = urdf_rs::JointType::Fixed;
        j.mimic = None;
    }
    urdf
}

/// The collision shapes of a URDF `geometry` of `link` at `base`, each with its pose in the
/// link's chain frame (parry's cylinders stand along y, URDF's along z); a mesh is read from
/// beside `urdf_file` as `opt` says, and may become several convex parts.
fn collider(
    geometry: &urdf_rs::Geometry,
    base: Isometry3<f64>,
    link: &str,
    urdf_file: &Path,
    opt: &LoadOptions,
    invalid: &dyn Fn(String) -> RobotError,
) -> Result<Vec<(SharedShape, Isometry3<f64>)>, RobotError> {
    Ok(vec![match geometry {
        urdf_rs::Geometry::Box { size } => {
            let h = vec3(size) / 2.0;
            check_positive(invalid, link, "box size", h.min())?;
            (
                SharedShape::cuboid(h.x as f32, h.y as f32, h.z as f32),
                base,
            )
        }
        urdf_rs::Geometry::Cylinder { radius, length } => {
            check_positive(invalid, link, "cylinder", radius.min(*length))?;
            // URDF cylinders are along z, parry's along y.
            let rot = UnitQuaternion::from_euler_angles(std::f64::consts::FRAC_PI_2, 0.0, 0.0);
            (
                SharedShape::cylinder((*length / 2.0) as f32, *radius as f32),
                base * rot,
            )
        }
        urdf_rs::Geometry::Capsule { radius, length } => {
            check_positive(invalid, link, "capsule", radius.min(*length))?;
            (
                SharedShape::capsule_z((*length / 2.0) as f32, *radius as f32),
                base,
            )
        }
        urdf_rs::Geometry::Sphere { radius } => {
            check_positive(invalid, link, "sphere", *radius)?;
            (SharedShape::ball(*radius as f32), base)
        }
        urdf_rs::Geometry::Mesh { filename, scale } => {
            let scale = scale.as_ref().map_or([1.0; 3], |s| s.0);
            return mesh_collider(filename, scale, base, link, urdf_file, opt, invalid);
        }
    }])
}

/// The convex parts (or triangle mesh) of the collision mesh `filename` of `link`, scaled by
/// `scale`, all at `base`.
fn mesh_collider(
    filename: &str,
    scale: [f64; 3],
    base: Isometry3<f64>,
    link: &str,
    urdf_file: &Path,
    opt: &LoadOptions,
    invalid: &dyn Fn(String) -> RobotError,
) -> Result<Vec<(SharedShape, Isometry3<f64>)>, RobotError> {
    if scale.iter().any(|c| !c.is_finite() || *c == 0.0) {
        return Err(invalid(format!(
            "link {link:?}: mesh {filename:?}: expected a non-zero finite scale, found {scale:?}"
        )));
    }
    let shapes = mesh::resolve(filename, urdf_file, &opt.meshes)
        .and_then(|file| {
            let m = mesh::read(&file, scale)?;
            mesh::colliders(&m, &file, &opt.meshes)
        })
        .map_err(|e| invalid(format!("link {link:?}: collision {e}")))?;
    Ok(shapes.into_iter().map(|s| (s, base)).collect())
}

fn check_positive(
    invalid: &dyn Fn(String) -> RobotError,
    link: &str,
    what: &str,
    v: f64,
) -> Result<(), RobotError> {
    if v > 0.0 && v.is_finite() {
        Ok(())
    } else {
        Err(invalid(format!(
            "link {link:?}: {what} dimensions must be positive and finite, found {v}"
        )))
    }
}
