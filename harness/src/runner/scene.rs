//! The `scene.json` an eval job that records its steps writes beside them: the simulator's arm,
//! sensor head and obstacles as the plain data of [`crate::results::scene`], which a replay
//! draws without the simulator.

use nalgebra::Isometry3;
use parry3d::shape::SharedShape;

use crate::env::EpisodeSpec;
use crate::results::scene::{
    Arm, Collider, Episode, Head, Joint, Obstacle, Pose, SceneFile, Sensor, Shape,
};
use crate::sim::obstacle::ObstacleSpec;
use crate::sim::robot::RobotModel;
use crate::sim::tof::SensorHeadConfig;

/// The scene of a job: `model`'s chain and colliders, `head`'s mounts (when a head is
/// simulated), and every episode's obstacles; `dt_s` the control period (s).
pub fn scene_file(
    model: &RobotModel,
    head: Option<&SensorHeadConfig>,
    episodes: &[EpisodeSpec],
    dt_s: f64,
) -> Result<SceneFile, String> {
    let colliders = model
        .shapes
        .iter()
        .map(|s| {
            Ok(Collider {
                link: s.link.clone(),
                frame: s.frame,
                local: pose(&s.local),
                shape: shape(&s.shape).ok_or_else(|| {
                    format!("link {:?}: a collider shape a replay cannot draw", s.link)
                })?,
            })
        })
        .collect::<Result<Vec<_>, String>>()?;
    let arm = Arm {
        name: model.name.clone(),
        joints: model
            .joints
            .iter()
            .map(|j| Joint {
                name: j.name.clone(),
                origin: pose(&j.origin),
                axis: [j.axis.x, j.axis.y, j.axis.z],
            })
            .collect(),
        tool: pose(&model.tool),
        colliders,
    };
    let head = head.map(|h| head_scene(model, h)).transpose()?;
    let episodes = episodes
        .iter()
        .enumerate()
        .map(|(i, e)| {
            Ok(Episode {
                episode: i,
                start_m: e.start_m,
                goal_m: e.goal_m,
                obstacles: e.obstacles.iter().map(obstacle).collect::<Result<_, _>>()?,
            })
        })
        .collect::<Result<Vec<_>, String>>()?;
    Ok(SceneFile {
        arm,
        head,
        control_dt_s: dt_s,
        episodes,
    })
}

/// The head's sensors in the chain frames they ride on (a mount on a link is composed with
/// that link's pose in its frame).
fn head_scene(model: &RobotModel, cfg: &SensorHeadConfig) -> Result<Head, String> {
    let sensors =
        cfg.resolved_mounts()
            .iter()
            .map(|m| {
                let (frame, at) = match &m.link {
                    Some(link) => {
                        let (k, p) = model.link_frames.get(link).ok_or_else(|| {
                            format!("sensor link {link:?} is not a link of the arm")
                        })?;
                        (Some(*k), *p)
                    }
                    None => (None, Isometry3::identity()),
                };
                let p = at * nalgebra::Point3::from(m.position_m);
                let d = at.rotation * nalgebra::Vector3::from(m.direction).normalize();
                Ok(Sensor {
                    frame,
                    position_m: [p.x, p.y, p.z],
                    direction: [d.x, d.y, d.z],
                })
            })
            .collect::<Result<Vec<_>, String>>()?;
    Ok(Head {
        sensors,
        max_range_m: cfg.max_range_m,
    })
}

fn obstacle(o: &ObstacleSpec) -> Result<Obstacle, String> {
    let parts = o
        .shape
        .parts()
        .iter()
        .map(|(p, s)| {
            shape(s).map(|s| (pose(p), s)).ok_or_else(|| {
                format!(
                    "an obstacle part ({}) a replay cannot draw",
                    o.shape.kind_name()
                )
            })
        })
        .collect::<Result<Vec<_>, String>>()?;
    Ok(Obstacle {
        kind: o.shape.kind_name().into(),
        parts,
        position_m: o.position_m,
        yaw_rad: o.yaw_rad,
        velocity_mps: o.velocity_mps,
        move_steps: o.move_steps,
    })
}

fn pose(p: &Isometry3<f64>) -> Pose {
    let t = p.translation.vector;
    let q = p.rotation.quaternion();
    Pose {
        xyz_m: [t.x, t.y, t.z],
        quat_xyzw: [q.i, q.j, q.k, q.w],
    }
}

/// The plain-data form of a parry shape; `None` for a kind no collider of the harness uses.
fn shape(s: &SharedShape) -> Option<Shape> {
    let v = |p: parry3d::math::Vector| [f64::from(p.x), f64::from(p.y), f64::from(p.z)];
    if let Some(b) = s.as_ball() {
        return Some(Shape::Ball {
            radius_m: f64::from(b.radius),
        });
    }
    if let Some(c) = s.as_cuboid() {
        return Some(Shape::Cuboid {
            half_m: v(c.half_extents),
        });
    }
    if let Some(c) = s.as_capsule() {
        return Some(Shape::Capsule {
            a_m: v(c.segment.a),
            b_m: v(c.segment.b),
            radius_m: f64::from(c.radius),
        });
    }
    if let Some(c) = s.as_cylinder() {
        return Some(Shape::Cylinder {
            half_height_m: f64::from(c.half_height),
            radius_m: f64::from(c.radius),
        });
    }
    if let Some(m) = s.as_trimesh() {
        return Some(Shape::Mesh {
            points_m: m.vertices().iter().copied().map(v).collect(),
            triangles: m.indices().to_vec(),
        });
    }
    let (points, triangles) = s.as_convex_polyhedron()?.to_trimesh();
    Some(Shape::Hull {
        points_m: points.into_iter().map(v).collect(),
        triangles,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{load_robot, RobotConfig};

    /// The chain as `scene.json` writes it, multiplied out as a replay does.
    fn fk(arm: &Arm, q: &[f64]) -> Isometry3<f64> {
        let iso = |p: &Pose| {
            Isometry3::from_parts(
                nalgebra::Translation3::from(nalgebra::Vector3::from(p.xyz_m)),
                nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                    p.quat_xyzw[3],
                    p.quat_xyzw[0],
                    p.quat_xyzw[1],
                    p.quat_xyzw[2],
                )),
            )
        };
        let mut t = Isometry3::identity();
        for (j, qi) in arm.joints.iter().zip(q) {
            let axis = nalgebra::Unit::new_normalize(nalgebra::Vector3::from(j.axis));
            t = t * iso(&j.origin) * nalgebra::UnitQuaternion::from_axis_angle(&axis, *qi);
        }
        t * iso(&arm.tool)
    }

    #[test]
    fn the_scene_chain_places_the_tcp_where_the_model_does() {
        let model = load_robot(&RobotConfig::default()).unwrap();
        let scene = scene_file(&model, Some(&SensorHeadConfig::default()), &[], 0.1).unwrap();
        assert_eq!(scene.arm.colliders.len(), model.shapes.len());
        assert_eq!(
            scene.head.as_ref().map(|h| h.sensors.len()),
            Some(SensorHeadConfig::default().total_count())
        );
        for q in [
            vec![0.0; 6],
            vec![0.3, -0.4, 1.1, 0.2, -0.7, 0.5],
            vec![-1.2, 0.5, 0.3, -1.0, 1.2, -2.0],
        ] {
            let (a, b) = (fk(&scene.arm, &q), model.fk(&q));
            assert!((a.translation.vector - b.translation.vector).norm() < 1e-12);
            assert!(a.rotation.angle_to(&b.rotation) < 1e-12);
        }
    }

    #[test]
    fn a_hull_becomes_a_closed_surface_and_a_triangle_mesh_keeps_its_own_triangles() {
        let corners: Vec<parry3d::math::Vector> = [
            [0.0, 0.0, 0.0],
            [0.1, 0.0, 0.0],
            [0.0, 0.2, 0.0],
            [0.0, 0.0, 0.3],
        ]
        .iter()
        .map(|p| parry3d::math::Vector::new(p[0], p[1], p[2]))
        .collect();
        let hull = SharedShape::convex_hull(&corners).unwrap();
        let Some(Shape::Hull {
            points_m,
            triangles,
        }) = shape(&hull)
        else {
            panic!("a convex polyhedron is not a hull");
        };
        assert_eq!(points_m.len(), 4);
        assert_eq!(triangles.len(), 4, "a tetrahedron has four faces");
        // Closed: every edge is shared by exactly two triangles.
        let mut edges = std::collections::BTreeMap::new();
        for t in &triangles {
            for k in 0..3 {
                let (a, b) = (t[k].min(t[(k + 1) % 3]), t[k].max(t[(k + 1) % 3]));
                *edges.entry((a, b)).or_insert(0) += 1;
            }
        }
        assert!(edges.values().all(|&n| n == 2), "{edges:?}");
        let vertices = points_m
            .iter()
            .map(|p| parry3d::math::Vector::new(p[0] as f32, p[1] as f32, p[2] as f32))
            .collect();
        let mesh = SharedShape::trimesh(vertices, triangles.clone()).unwrap();
        match shape(&mesh) {
            Some(Shape::Mesh {
                points_m: p,
                triangles: t,
            }) => {
                assert_eq!((p.len(), t.len()), (4, 4), "a mesh keeps its own triangles")
            }
            other => panic!("a triangle mesh became {other:?}"),
        }
    }

    #[test]
    fn a_moving_obstacle_stands_where_the_simulator_puts_it_and_stops_after_its_steps() {
        let spec = ObstacleSpec {
            shape: crate::sim::obstacle::ShapeSpec::Human { height_m: 1.7 },
            position_m: [0.5, -0.4, 0.0],
            yaw_rad: 0.3,
            appear_step: 5,
            velocity_mps: [0.0, 0.5, 0.0],
            move_steps: Some(10),
            appear_after: None,
        };
        let o = obstacle(&spec).unwrap();
        assert_eq!(o.parts.len(), 6, "a human is six parts");
        let at = |t| o.position_at(t, 0.1);
        assert!((at(4)[1] - (-0.4 + 0.2)).abs() < 1e-12);
        assert_eq!(at(10), at(30));
        let sc = crate::sim::obstacle::Scene::all_present(std::slice::from_ref(&spec), 7, 0.1);
        let world = sc.present_parts().next().unwrap().0.translation;
        let local = o.parts[0].0.xyz_m;
        let (s, c) = spec.yaw_rad.sin_cos();
        let p = at(7);
        let want = [
            p[0] + c * local[0] - s * local[1],
            p[1] + s * local[0] + c * local[1],
        ];
        assert!((f64::from(world.x) - want[0]).abs() < 1e-5);
        assert!((f64::from(world.y) - want[1]).abs() < 1e-5);
    }
}
