//! Robot model: URDF loading, forward kinematics against a hand-written chain, IK accuracy,
//! and a second, different URDF working without code changes.

use harness::config::load_robot;
use harness::config::{EnvConfig, RobotConfig};
use harness::sim::builtin_robot;
use harness::sim::robot::{IkOptions, RobotModel};
use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::Path;

fn rv12() -> RobotModel {
    load_robot(&RobotConfig::default()).expect("built-in robot loads")
}

fn rz(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}
fn ry(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
}

/// The RV-13FRL chain of the robot notes, written out by hand with rotation matrices.
fn hand_fk(q: &[f64]) -> (Vector3<f64>, Matrix3<f64>) {
    let offsets = [
        Vector3::new(0.0, 0.0, 0.0),
        Vector3::new(0.13, 0.0, 0.45),
        Vector3::new(0.0, 0.0, 0.565),
        Vector3::new(-0.065, 0.0, 0.0),
        Vector3::new(0.0, 0.0, 0.69),
        Vector3::new(0.0, 0.0, 0.097),
    ];
    let rots: [fn(f64) -> Matrix3<f64>; 6] = [rz, ry, ry, rz, ry, rz];
    let mut p = Vector3::zeros();
    let mut r = Matrix3::identity();
    for i in 0..6 {
        p += r * offsets[i];
        r *= rots[i](q[i]);
    }
    p += r * Vector3::new(0.0, 0.0, 0.10);
    (p, r)
}

#[test]
fn fk_matches_hand_computed_positions_at_zero_and_home() {
    let m = rv12();
    assert_eq!(m.dof(), 6);
    let zero = m.fk(&[0.0; 6]).translation.vector;
    // Straight up: x = 0.13 − 0.065, z = 0.45 + 0.565 + 0.69 + 0.097 + 0.10.
    assert!(
        (zero - Vector3::new(0.065, 0.0, 1.902)).norm() < 1e-12,
        "{zero}"
    );
    let home: Vec<f64> = [0.0, 0.0, 90.0, 0.0, 90.0, 0.0]
        .iter()
        .map(|d: &f64| d.to_radians())
        .collect();
    let h = m.fk(&home);
    // Forearm horizontal, tool down: x = 0.13 + 0.69, z = 0.45 + 0.565 + 0.065 − 0.197.
    assert!((h.translation.vector - Vector3::new(0.82, 0.0, 0.883)).norm() < 1e-12);
    let down = h.rotation * Vector3::z();
    assert!(
        (down - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-12,
        "tool points down at home"
    );
}

#[test]
fn fk_matches_hand_written_chain_at_random_angles() {
    let m = rv12();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for _ in 0..200 {
        let q: Vec<f64> = m
            .joints
            .iter()
            .map(|j| rng.random_range(j.lower..j.upper))
            .collect();
        let (p, r) = hand_fk(&q);
        let t = m.fk(&q);
        assert!((t.translation.vector - p).norm() < 1e-12);
        assert!((t.rotation.to_rotation_matrix().matrix() - r).norm() < 1e-12);
    }
}

#[test]
fn joint_limits_are_the_papers_rv12sdl_ranges_and_speeds_the_rv13frl_ones() {
    let m = rv12();
    let deg: Vec<(f64, f64)> = m
        .joints
        .iter()
        .map(|j| (j.lower.to_degrees(), j.upper.to_degrees()))
        .collect();
    let want = [
        (-170.0, 170.0),
        (-100.0, 130.0),
        (-130.0, 160.0),
        (-160.0, 160.0),
        (-120.0, 120.0),
        (-360.0, 360.0),
    ];
    for (g, w) in deg.iter().zip(want) {
        assert!(
            (g.0 - w.0).abs() < 1e-3 && (g.1 - w.1).abs() < 1e-3,
            "{g:?} vs {w:?}"
        );
    }
    assert!((m.joints[0].max_velocity - 4.08407).abs() < 1e-9);
    assert!((m.joints[5].max_velocity - 12.56637).abs() < 1e-9);
}

#[test]
fn jacobian_matches_finite_differences() {
    let m = rv12();
    let q = [0.3, -0.2, 1.4, 0.5, 1.1, -0.7];
    let (jac, _) = m.jacobian(&q);
    let h = 1e-6;
    for i in 0..6 {
        let mut qp = q;
        qp[i] += h;
        let mut qm = q;
        qm[i] -= h;
        let dp = (m.fk(&qp).translation.vector - m.fk(&qm).translation.vector) / (2.0 * h);
        for r in 0..3 {
            assert!(
                (jac[(r, i)] - dp[r]).abs() < 1e-6,
                "J[{r},{i}] {} vs {}",
                jac[(r, i)],
                dp[r]
            );
        }
    }
}

#[test]
fn the_clearance_gradient_predicts_how_a_link_point_moves_when_the_tcp_steps() {
    // A point on the forearm (frame 3) and one on the wrist (frame 5), each 0.1 m from a fixed
    // obstacle point; the TCP steps 0.1 mm along each axis at the fixed tool orientation and the
    // IK moves the joints. The distance's change must be what the gradient says.
    let m = rv12();
    let cfg = EnvConfig::paper();
    let home: Vec<f64> = cfg.robot.home_deg.iter().map(|d| d.to_radians()).collect();
    let tcp0 = m.fk(&home);
    let mut frames = Vec::new();
    m.frames(&home, &mut frames);
    let opt = IkOptions::default();
    for (frame, local, offset) in [
        (3, Vector3::new(0.05, 0.0, 0.2), Vector3::new(0.0, 0.1, 0.0)),
        (
            5,
            Vector3::new(0.0, 0.0, 0.05),
            Vector3::new(0.06, 0.0, -0.08),
        ),
    ] {
        let a = frames[frame] * nalgebra::Point3::from(local);
        let b = a.coords + offset;
        let g = m.clearance_gradient(&home, frame, a.coords.into(), b.into(), opt.damping);
        let d0 = (a.coords - b).norm();
        let h = 1e-4;
        let mut moved_along_tcp = 0.0f64;
        for i in 0..3 {
            let mut p = tcp0.translation.vector;
            p[i] += h;
            let target = Isometry3::from_parts(Translation3::from(p), tcp0.rotation);
            let sol = m.ik(&target, &home, &home, &opt);
            assert!(sol.converged);
            let mut f = Vec::new();
            m.frames(&sol.q, &mut f);
            let a1 = f[frame] * nalgebra::Point3::from(local);
            let fd = ((a1.coords - b).norm() - d0) / h;
            assert!(
                (fd - g[i]).abs() < 2e-3,
                "frame {frame}, axis {i}: finite difference {fd} vs gradient {}",
                g[i]
            );
            moved_along_tcp += fd.abs();
        }
        // The control: the point does move with the TCP (a zero gradient would pass above).
        assert!(moved_along_tcp > 0.1, "frame {frame}: {moved_along_tcp}");
    }
    // A point of the base does not move with the TCP.
    let base = m.clearance_gradient(&home, 0, [0.0, 0.0, 0.1], [0.2, 0.0, 0.1], opt.damping);
    assert_eq!(base, [0.0; 3]);
}

#[test]
fn ik_reaches_1000_random_workspace_points_below_0_1_mm_with_fixed_orientation() {
    let m = rv12();
    let cfg = EnvConfig::paper();
    let home: Vec<f64> = cfg.robot.home_deg.iter().map(|d| d.to_radians()).collect();
    let rot = m.fk(&home).rotation;
    let ws = cfg.episode.workspace;
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut worst: f64 = 0.0;
    for _ in 0..1000 {
        let p = Vector3::new(
            rng.random_range(ws.min_m[0]..ws.max_m[0]),
            rng.random_range(ws.min_m[1]..ws.max_m[1]),
            rng.random_range(ws.min_m[2]..ws.max_m[2]),
        );
        let target = Isometry3::from_parts(Translation3::from(p), rot);
        let sol = m.ik(&target, &home, &home, &IkOptions::default());
        assert!(
            sol.converged,
            "unreached {p:?}: {:.4} mm",
            sol.pos_err_m * 1e3
        );
        let got = m.fk(&sol.q);
        let e = (got.translation.vector - p).norm();
        worst = worst.max(e);
        assert!((got.rotation.inverse() * rot).angle() < 1e-4);
        for (qi, j) in sol.q.iter().zip(&m.joints) {
            assert!(
                *qi >= j.lower && *qi <= j.upper,
                "joint {} out of limits",
                j.name
            );
        }
    }
    assert!(worst < 1e-4, "worst IK error {worst} m");
}

#[test]
fn ik_reports_unreachable_points_as_not_converged() {
    let m = rv12();
    let home: Vec<f64> = [0.0, 0.0, 90.0, 0.0, 90.0, 0.0]
        .iter()
        .map(|d: &f64| d.to_radians())
        .collect();
    let rot = m.fk(&home).rotation;
    for p in [[3.0, 0.0, 0.8], [0.0, 0.0, 4.0], [-2.5, 1.0, 0.2]] {
        let target = Isometry3::from_parts(Translation3::new(p[0], p[1], p[2]), rot);
        let sol = m.ik(&target, &home, &home, &IkOptions::default());
        assert!(
            !sol.converged,
            "{p:?} is out of reach but IK claimed success"
        );
        assert!(sol.pos_err_m > 0.1);
    }
}

#[test]
fn a_second_different_urdf_works_without_code_changes() {
    let text = builtin_robot("offset6").expect("offset6 ships");
    let m = RobotModel::from_urdf_str(text, "tool_tip", Path::new("offset6.urdf")).expect("loads");
    assert_eq!(m.dof(), 6);
    assert_eq!(m.joints[0].name, "a1");
    // Zero pose, by hand: base 0.30 + pedestal 0.10; shoulder (0.10, 0.12, 0.30); elbow back
    // (0, −0.12, 0.50); forearm 0.62 + wrist 0.08 + tool 0.09 along x.
    let zero = m.fk(&[0.0; 6]).translation.vector;
    assert!(
        (zero - Vector3::new(0.10 + 0.62 + 0.08 + 0.09, 0.0, 0.40 + 0.30 + 0.50)).norm() < 1e-12,
        "{zero}"
    );
    // IK round trip at random reachable poses.
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let home = [0.0, 0.3, 0.6, 0.0, 0.67, 0.0];
    let mut ok = 0;
    for _ in 0..200 {
        let q: Vec<f64> = home
            .iter()
            .map(|h| h + rng.random_range(-0.3..0.3))
            .collect();
        let target = m.fk(&q);
        let sol = m.ik(&target, &home, &home, &IkOptions::default());
        if sol.converged {
            ok += 1;
            assert!((m.fk(&sol.q).translation.vector - target.translation.vector).norm() < 1e-5);
        }
    }
    assert!(ok >= 195, "offset6 IK converged on {ok}/200");
    // And the whole environment runs on it with a matching config.
    let mut cfg = EnvConfig::paper();
    cfg.robot.model = "offset6".into();
    cfg.robot.tcp_link = "tool_tip".into();
    cfg.robot.home_deg = home.iter().map(|r: &f64| r.to_degrees()).collect();
    cfg.episode.workspace.min_m = [0.55, -0.3, 0.5];
    cfg.episode.workspace.max_m = [0.8, 0.3, 0.75];
    cfg.episode.obstacle_region.min_m = [0.65, -0.05, 0.6];
    cfg.episode.obstacle_region.max_m = [0.75, 0.05, 0.6];
    let mut env = harness::env::ReachAvoidEnv::new(cfg, 3).expect("env on offset6");
    use agents::GoalEnv;
    env.reset(Some(1)).expect("reset");
    for _ in 0..10 {
        env.step(&[0.5, -0.5, 0.2]).expect("step");
    }
}

#[test]
fn malformed_or_unsupported_urdfs_are_rejected_with_the_element_named() {
    let bad_tcp = RobotModel::from_urdf_str(
        builtin_robot("rv12sdl").unwrap(),
        "nope",
        Path::new("x.urdf"),
    )
    .unwrap_err();
    assert!(bad_tcp.to_string().contains("robot.tcp_link"), "{bad_tcp}");
    let garbage =
        RobotModel::from_urdf_str("<robot><link", "tcp", Path::new("g.urdf")).unwrap_err();
    assert!(garbage.to_string().contains("g.urdf"), "{garbage}");
    let prismatic = builtin_robot("rv12sdl").unwrap().replacen(
        "name=\"j3\" type=\"revolute\"",
        "name=\"j3\" type=\"prismatic\"",
        1,
    );
    let e = RobotModel::from_urdf_str(&prismatic, "tcp", Path::new("p.urdf")).unwrap_err();
    assert!(e.to_string().contains("j3"), "{e}");
    let neg =
        builtin_robot("rv12sdl")
            .unwrap()
            .replacen("radius=\"0.085\"", "radius=\"-0.085\"", 1);
    let e = RobotModel::from_urdf_str(&neg, "tcp", Path::new("n.urdf")).unwrap_err();
    assert!(e.to_string().contains("link2"), "{e}");
}

#[test]
fn rotation_helpers_are_consistent_with_nalgebra() {
    let q = UnitQuaternion::from_euler_angles(0.0, 0.4, 0.0);
    assert!((q.to_rotation_matrix().matrix() - ry(0.4)).norm() < 1e-12);
}
