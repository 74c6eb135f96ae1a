//! Bringing an arm: mesh collision geometry (STL, OBJ, Collada) with the URDF's scale, where a
//! mesh URI points, joints off the chain held (mimic joints following), the collider choices
//! against analytic shapes, and bad robot files refused with file, link or joint named.

mod common;

use harness::sim::mesh::{MeshColliders, MeshOptions};
use harness::sim::robot::{LoadOptions, RobotModel};
use nalgebra::{Isometry3, Vector3};
use rapier3d_urdf::urdf_rs::JointType;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn arm7_urdf() -> PathBuf {
    common::repo().join("harness/robots/arm7/urdf/arm7.urdf")
}

/// arm7's home pose (deg): tool straight down, TCP near (0.50, 0, 0.40) m.
const ARM7_HOME_DEG: [f64; 7] = [0.0, 17.6, 0.0, 86.0, 0.0, 76.4, 0.0];

/// The world-frame AABB (m) of every collider of `link` at joint angles `q`.
fn link_aabb(m: &RobotModel, link: &str, q: &[f64]) -> ([f64; 3], [f64; 3]) {
    let mut frames = Vec::new();
    m.frames(q, &mut frames);
    let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    for s in m.shapes.iter().filter(|s| s.link == link) {
        let pose = harness::sim::robot::to_parry(&(frames[s.frame] * s.local));
        let bb = s.shape.compute_aabb(&pose);
        for i in 0..3 {
            lo[i] = lo[i].min(f64::from(bb.mins[i]));
            hi[i] = hi[i].max(f64::from(bb.maxs[i]));
        }
    }
    (lo, hi)
}

#[test]
fn arm7_loads_its_stl_obj_and_collada_meshes_in_metres_with_its_gripper_held() {
    let m = RobotModel::load(&arm7_urdf(), "tcp", &LoadOptions::default()).expect("arm7 loads");
    assert_eq!(m.dof(), 7);
    // base (ASCII STL in cm, scaled), seven links (binary STL), hand (OBJ), two fingers (DAE).
    assert_eq!(m.shapes.len(), 11, "{:?}", m.shapes);
    assert_eq!(
        m.held_joints,
        BTreeMap::from([
            ("finger_joint_left".to_string(), 0.0),
            ("finger_joint_right".to_string(), 0.0)
        ])
    );
    let zero = [0.0; 7];
    // The base's mesh is 9 cm in radius and 20 cm tall once the URDF's scale is applied.
    let (lo, hi) = link_aabb(&m, "base_link", &zero);
    assert!((hi[0] - 0.09).abs() < 1e-4 && (hi[2] - 0.20).abs() < 1e-4 && lo[2].abs() < 1e-6);
    // The Collada finger is written in millimetres with <unit meter="0.001">: 2 cm wide.
    let (lo, hi) = link_aabb(&m, "finger_left", &zero);
    assert!((hi[0] - lo[0] - 0.02).abs() < 1e-4, "{lo:?} {hi:?}");
    // Straight up, the fingertips reach the TCP, 1.40 m above the floor.
    assert!((hi[2] - 1.40).abs() < 1e-4, "{hi:?}");
    assert!((m.fk(&zero).translation.vector - Vector3::new(0.0, 0.0, 1.40)).norm() < 1e-9);
    let home: Vec<f64> = ARM7_HOME_DEG.iter().map(|d| d.to_radians()).collect();
    let tcp = m.fk(&home);
    assert!(
        (tcp.translation.vector - Vector3::new(0.50, 0.0, 0.40)).norm() < 5e-3,
        "{}",
        tcp.translation.vector
    );
    assert!(
        (tcp.rotation * Vector3::z()).z < -0.999,
        "the tool points down at home"
    );
}

#[test]
fn a_held_finger_moves_its_link_and_the_mimic_finger_follows() {
    let opt = LoadOptions {
        hold_joints: BTreeMap::from([("finger_joint_left".to_string(), 0.03)]),
        ..Default::default()
    };
    let closed = RobotModel::load(&arm7_urdf(), "tcp", &LoadOptions::default()).unwrap();
    let open = RobotModel::load(&arm7_urdf(), "tcp", &opt).unwrap();
    assert_eq!(open.held_joints["finger_joint_right"], 0.03);
    let q = [0.0; 7];
    let (l0, _) = link_aabb(&closed, "finger_left", &q);
    let (l1, _) = link_aabb(&open, "finger_left", &q);
    let (_, r0) = link_aabb(&closed, "finger_right", &q);
    let (_, r1) = link_aabb(&open, "finger_right", &q);
    assert!(
        (l1[1] - l0[1] - 0.03).abs() < 1e-5,
        "left finger opens along +y"
    );
    assert!(
        (r0[1] - r1[1] - 0.03).abs() < 1e-5,
        "the mimic finger opens along −y"
    );
    // The physics multibody is built from the same arm: held joints become fixed there.
    let fixed = open
        .urdf
        .joints
        .iter()
        .filter(|j| j.name.starts_with("finger"))
        .all(|j| j.joint_type == JointType::Fixed);
    assert!(fixed);
}

/// A cube of half-size `h` (m) centred at the origin: 8 vertices, 12 outward triangles.
fn cube(h: f32) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
    let v: Vec<[f32; 3]> = (0..8)
        .map(|i| {
            let s = |b: u32| if i & b != 0 { h } else { -h };
            [s(4), s(2), s(1)]
        })
        .collect();
    let quads = [
        [0, 1, 3, 2],
        [4, 6, 7, 5],
        [0, 4, 5, 1],
        [2, 3, 7, 6],
        [0, 2, 6, 4],
        [1, 5, 7, 3],
    ];
    let t = quads
        .iter()
        .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
        .collect();
    (v, t)
}

/// A binary STL whose header starts with "solid", as some CAD exporters write it (a reader
/// must not take it for ASCII).
fn write_stl_binary(path: &Path, v: &[[f32; 3]], t: &[[u32; 3]]) {
    // A newline after the name, as some exporters write it: the loader then expects facets.
    let mut b = b"solid exported as binary\n".to_vec();
    b.resize(80, b' ');
    b.extend_from_slice(&(t.len() as u32).to_le_bytes());
    for tri in t {
        b.extend_from_slice(&[0u8; 12]);
        for &i in tri {
            for c in v[i as usize] {
                b.extend_from_slice(&c.to_le_bytes());
            }
        }
        b.extend_from_slice(&[0u8; 2]);
    }
    std::fs::write(path, b).unwrap();
}

fn write_stl_ascii(path: &Path, v: &[[f32; 3]], t: &[[u32; 3]]) {
    let mut s = String::from("solid cube\n");
    for tri in t {
        s.push_str(" facet normal 0 0 0\n  outer loop\n");
        for &i in tri {
            let p = v[i as usize];
            s.push_str(&format!("   vertex {} {} {}\n", p[0], p[1], p[2]));
        }
        s.push_str("  endloop\n endfacet\n");
    }
    s.push_str("endsolid cube\n");
    std::fs::write(path, s).unwrap();
}

fn write_obj(path: &Path, v: &[[f32; 3]], t: &[[u32; 3]]) {
    let mut s = String::from("mtllib absent.mtl\n");
    for p in v {
        s.push_str(&format!("v {} {} {}\n", p[0], p[1], p[2]));
    }
    for tri in t {
        s.push_str(&format!("f {} {} {}\n", tri[0] + 1, tri[1] + 1, tri[2] + 1));
    }
    std::fs::write(path, s).unwrap();
}

/// A two-joint URDF whose `link2` collides with the mesh `filename` (scaled by `scale`), plus
/// `extra` XML inside `<robot>`.
fn two_joint_urdf(filename: &str, scale: &str, extra: &str) -> String {
    format!(
        r#"<robot name="t">
  <link name="base"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="link1"/>
    <origin xyz="0 0 0.3"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <link name="link1"/>
  <joint name="j2" type="revolute"><parent link="link1"/><child link="link2"/>
    <origin xyz="0 0 0.2"/><axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="1" velocity="1"/></joint>
  <link name="link2"><collision><origin xyz="0 0 0.25"/><geometry><mesh filename="{filename}" {scale}/></geometry></collision></link>
  <joint name="tj" type="fixed"><parent link="link2"/><child link="tcp"/><origin xyz="0 0 0.5"/></joint>
  <link name="tcp"/>
  {extra}
</robot>"#
    )
}

/// Loads `urdf` text written to `dir/robot.urdf` with `opt`.
fn load_in(dir: &Path, urdf: &str, opt: &LoadOptions) -> Result<RobotModel, String> {
    let file = dir.join("robot.urdf");
    std::fs::write(&file, urdf).unwrap();
    RobotModel::load(&file, "tcp", opt).map_err(|e| e.to_string())
}

/// Distance (m) from world point `p` to `m`'s colliders at q = 0.
fn distance(m: &RobotModel, p: [f32; 3]) -> f64 {
    let mut frames = Vec::new();
    m.frames(&[0.0, 0.0], &mut frames);
    m.shapes
        .iter()
        .map(|s| {
            let pose: Isometry3<f64> = frames[s.frame] * s.local;
            let local = pose.inverse_transform_point(&nalgebra::Point3::new(
                f64::from(p[0]),
                f64::from(p[1]),
                f64::from(p[2]),
            ));
            let lp = parry3d::math::Vector::new(local.x as f32, local.y as f32, local.z as f32);
            f64::from(s.shape.distance_to_local_point(lp, true))
        })
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn every_mesh_format_and_collider_choice_matches_the_box_it_describes() {
    let dir = common::tmpdir("robots-formats");
    // The cube is written in millimetres (half 50) and scaled to metres by the URDF.
    let (v, t) = cube(50.0);
    write_stl_binary(&dir.join("cube_bin.stl"), &v, &t);
    write_stl_ascii(&dir.join("cube_ascii.STL"), &v, &t);
    write_obj(&dir.join("cube.obj"), &v, &t);
    let scale = r#"scale="0.001 0.001 0.001""#;
    let cache = dir.join("cache");
    // The box link2 holds at q = 0: centre (0, 0, 0.75), half 0.05.
    let probes: [([f32; 3], f64); 4] = [
        ([0.0, 0.0, 0.75], 0.0),                 // inside
        ([0.2, 0.0, 0.75], 0.15),                // off a face
        ([0.0, 0.0, 0.9], 0.1),                  // above
        ([0.15, 0.15, 0.75], 0.1f64.hypot(0.1)), // off an edge
    ];
    for file in ["cube_bin.stl", "cube_ascii.STL", "cube.obj", "file://CUBE"] {
        let file = file.replace("CUBE", &dir.join("cube.obj").to_string_lossy());
        for colliders in [
            MeshColliders::ConvexHull,
            MeshColliders::Trimesh,
            MeshColliders::ConvexDecomposition,
        ] {
            let opt = LoadOptions {
                meshes: MeshOptions {
                    colliders,
                    cache_dir: Some(cache.clone()),
                    ..Default::default()
                },
                ..Default::default()
            };
            let m = load_in(&dir, &two_joint_urdf(&file, scale, ""), &opt)
                .unwrap_or_else(|e| panic!("{file} {colliders:?}: {e}"));
            for (p, want) in probes {
                let got = distance(&m, p);
                // A triangle mesh is hollow: its inside is at the surface's distance.
                let want = if colliders == MeshColliders::Trimesh && want == 0.0 {
                    0.05
                } else {
                    want
                };
                assert!(
                    (got - want).abs() < 2e-3,
                    "{file} {colliders:?} at {p:?}: {got} m, expected {want} m"
                );
            }
        }
    }
    // One decomposition per mesh content: the three cube files are the same mesh.
    let cached = harness::sim::mesh::cached_decompositions(&MeshOptions {
        cache_dir: Some(cache.clone()),
        ..Default::default()
    });
    assert_eq!(cached, 1, "decompositions are cached by content");
}

#[test]
fn package_uris_are_found_in_package_paths_ros_package_path_and_the_urdf_folders() {
    let dir = common::tmpdir("robots-packages");
    let (v, t) = cube(0.05);
    let pkg = dir.join("share/my_arm/meshes");
    std::fs::create_dir_all(&pkg).unwrap();
    write_stl_binary(&pkg.join("cube.stl"), &v, &t);
    let urdf = two_joint_urdf("package://my_arm/meshes/cube.stl", "", "");
    // Not beside the URDF: refused, saying where it looked.
    let e = load_in(&dir, &urdf, &LoadOptions::default()).unwrap_err();
    assert!(
        e.contains("robot.urdf") && e.contains("link2") && e.contains("my_arm"),
        "{e}"
    );
    assert!(e.contains("package_paths"), "{e}");
    let opt = LoadOptions {
        meshes: MeshOptions {
            package_paths: vec![dir.join("share")],
            ..Default::default()
        },
        ..Default::default()
    };
    load_in(&dir, &urdf, &opt).expect("found in robot.package_paths");
    // A package folder itself on the path (its name is the package's) works too.
    let opt = LoadOptions {
        meshes: MeshOptions {
            package_paths: vec![dir.join("share/my_arm")],
            ..Default::default()
        },
        ..Default::default()
    };
    load_in(&dir, &urdf, &opt).expect("found in a folder named for the package");
    // ROS_PACKAGE_PATH is searched after robot.package_paths (no other test of this process
    // resolves a package that only it holds).
    std::env::set_var(
        "ROS_PACKAGE_PATH",
        format!("/nonexistent:{}", dir.join("share").display()),
    );
    let found = load_in(&dir, &urdf, &LoadOptions::default());
    std::env::remove_var("ROS_PACKAGE_PATH");
    found.expect("found through ROS_PACKAGE_PATH");
    // The URDF inside the package (my_arm/urdf/robot.urdf) finds its own package's meshes.
    let inside = dir.join("share/my_arm/urdf");
    std::fs::create_dir_all(&inside).unwrap();
    load_in(&inside, &urdf, &LoadOptions::default()).expect("found from the URDF's folders");
}

/// The error of loading `urdf` (written in a fresh folder holding a good cube mesh `cube.stl`).
fn refusal(name: &str, urdf: &str, opt: &LoadOptions, files: &[(&str, &[u8])]) -> String {
    let dir = common::tmpdir(name);
    let (v, t) = cube(0.05);
    write_stl_binary(&dir.join("cube.stl"), &v, &t);
    for (f, bytes) in files {
        std::fs::write(dir.join(f), bytes).unwrap();
    }
    match load_in(&dir, urdf, opt) {
        Ok(_) => panic!("{name}: loaded"),
        Err(e) => e,
    }
}

#[test]
fn bad_robot_files_are_refused_naming_the_file_the_link_or_the_joint() {
    let none = LoadOptions::default();
    let e = refusal("missing", &two_joint_urdf("gone.stl", "", ""), &none, &[]);
    assert!(
        e.contains("robot.urdf") && e.contains("\"link2\"") && e.contains("gone.stl"),
        "{e}"
    );
    let e = refusal(
        "package",
        &two_joint_urdf("package://nowhere/cube.stl", "", ""),
        &none,
        &[],
    );
    assert!(e.contains("\"nowhere\"") && e.contains("not found"), "{e}");
    let mut corrupt = vec![0u8; 80];
    corrupt.extend_from_slice(&1000u32.to_le_bytes());
    corrupt.extend_from_slice(&[7u8; 100]);
    let e = refusal(
        "corrupt",
        &two_joint_urdf("bad.stl", "", ""),
        &none,
        &[("bad.stl", &corrupt)],
    );
    assert!(e.contains("\"link2\"") && e.contains("bad.stl"), "{e}");
    let flat = "solid flat\n facet normal 0 0 1\n  outer loop\n   vertex 0 0 0\n   vertex 1 0 0\n   vertex 0 1 0\n  endloop\n endfacet\n facet normal 0 0 1\n  outer loop\n   vertex 1 0 0\n   vertex 1 1 0\n   vertex 0 1 0\n  endloop\n endfacet\nendsolid flat\n";
    let e = refusal(
        "flat",
        &two_joint_urdf("flat.stl", "", ""),
        &none,
        &[("flat.stl", flat.as_bytes())],
    );
    assert!(
        e.contains("\"link2\"") && e.contains("flat.stl") && e.contains("flat"),
        "{e}"
    );
    let e = refusal(
        "millimetres",
        &two_joint_urdf("mm.stl", "", ""),
        &none,
        &[("mm.stl", &{
            let (v, t) = cube(50.0);
            let f = std::env::temp_dir().join(format!("mm-{}.stl", std::process::id()));
            write_stl_binary(&f, &v, &t);
            std::fs::read(&f).unwrap()
        })],
    );
    assert!(e.contains("mm.stl") && e.contains("millimetres"), "{e}");
    let e = refusal(
        "zero-scale",
        &two_joint_urdf("cube.stl", r#"scale="1 0 1""#, ""),
        &none,
        &[],
    );
    assert!(e.contains("scale"), "{e}");
    let finger = r#"<joint name="f1" type="prismatic"><parent link="link2"/><child link="fl"/>
      <axis xyz="0 1 0"/><limit lower="0" upper="0.04" effort="1" velocity="1"/></joint><link name="fl"/>
      <joint name="f2" type="prismatic"><parent link="link2"/><child link="fr"/>
      <axis xyz="0 1 0"/><limit lower="0" upper="0.04" effort="1" velocity="1"/><mimic joint="f1"/></joint><link name="fr"/>"#;
    let with_finger = two_joint_urdf("cube.stl", "", finger);
    let hold = |k: &str, v: f64| LoadOptions {
        hold_joints: BTreeMap::from([(k.to_string(), v)]),
        ..Default::default()
    };
    let e = refusal("outside", &with_finger, &hold("f1", 0.05), &[]);
    assert!(
        e.contains("robot.hold_joints.f1") && e.contains("[0, 0.04]") && e.contains("0.05"),
        "{e}"
    );
    let e = refusal("unknown", &with_finger, &hold("f9", 0.0), &[]);
    assert!(e.contains("\"f9\"") && e.contains("f1"), "{e}");
    let e = refusal("mimic", &with_finger, &hold("f2", 0.01), &[]);
    assert!(e.contains("mimics \"f1\""), "{e}");
    let e = refusal("chain", &with_finger, &hold("j1", 0.1), &[]);
    assert!(e.contains("on the chain") && e.contains("home_deg"), "{e}");
    let chain_mimic = two_joint_urdf(
        "cube.stl",
        "",
        &finger.replace("joint=\"f1\"", "joint=\"j2\""),
    );
    let e = refusal("chain-mimic", &chain_mimic, &none, &[]);
    assert!(e.contains("\"f2\"") && e.contains("\"j2\""), "{e}");
    // A missing visual mesh does not matter: only collision geometry is read.
    let visual = two_joint_urdf("cube.stl", "", "")
        .replace("<link name=\"link1\"/>", "<link name=\"link1\"><visual><geometry><mesh filename=\"package://gone/v.dae\"/></geometry></visual></link>");
    let dir = common::tmpdir("robots-visual");
    let (v, t) = cube(0.05);
    write_stl_binary(&dir.join("cube.stl"), &v, &t);
    load_in(&dir, &visual, &none).expect("a missing visual mesh is not an error");
}

/// arm7 as a scenario loads it (home pose from `ARM7_HOME_DEG`, self-collision pairs chosen).
fn arm7_env_model() -> RobotModel {
    let mut cfg = harness::config::RobotConfig {
        urdf: Some(arm7_urdf()),
        home_deg: ARM7_HOME_DEG.to_vec(),
        ..Default::default()
    };
    cfg.tcp_link = "tcp".into();
    harness::config::load_robot(&cfg).expect("arm7 loads")
}

#[test]
fn a_folded_wrist_touches_its_own_forearm_and_adjacent_links_are_not_checked() {
    let m = arm7_env_model();
    let poses = |q: &[f64]| {
        let (mut f, mut p) = (Vec::new(), Vec::new());
        harness::sim::pose_links(&m, q, &mut f, &mut p);
        p
    };
    let home: Vec<f64> = ARM7_HOME_DEG.iter().map(|d| d.to_radians()).collect();
    assert_eq!(m.self_contact(&poses(&home)), None, "home is free");
    assert_eq!(
        m.self_contact(&poses(&[0.0; 7])),
        None,
        "straight up is free"
    );
    // The wrist bent to its limit folds the hand back onto link5.
    let folded = [0.0, 0.0, 0.0, 0.0, 0.0, 120f64.to_radians(), 0.0];
    let [i, j] = m
        .self_contact(&poses(&folded))
        .expect("the folded wrist self-collides");
    let pair = [m.shapes[i].link.as_str(), m.shapes[j].link.as_str()];
    assert!(pair.contains(&"link5"), "{pair:?}");
    // Neighbours along the chain touch by construction and are left out, named in the record.
    let adjacent: Vec<_> = m
        .self_excluded
        .iter()
        .filter(|e| e.reason == "adjacent")
        .map(|e| e.links.clone())
        .collect();
    assert!(adjacent.contains(&["link4".to_string(), "link5".to_string()]));
    assert!(adjacent.contains(&["hand".to_string(), "finger_left".to_string()]));
    assert!(!m.self_pairs.is_empty());
}

#[test]
fn a_pair_touching_at_home_is_left_out_of_the_self_collision_check() {
    let dir = common::tmpdir("robots-home-touch");
    let (v, t) = cube(0.05);
    write_stl_binary(&dir.join("cube.stl"), &v, &t);
    // The base's box reaches up into link2's cube at q = 0: they touch at home, two joints apart.
    let urdf = two_joint_urdf("cube.stl", "", "").replace(
        "<link name=\"base\"/>",
        "<link name=\"base\"><collision><origin xyz=\"0 0 0.5\"/><geometry><box size=\"0.1 0.1 0.6\"/></geometry></collision></link>",
    );
    let mut m = load_in(&dir, &urdf, &LoadOptions::default()).unwrap();
    m.set_self_collision_pairs(&[0.0, 0.0]);
    assert!(m.self_pairs.is_empty());
    assert_eq!(
        m.self_excluded,
        vec![harness::sim::robot::ExcludedPair {
            links: ["base".into(), "link2".into()],
            reason: "touching_at_home".into()
        }]
    );
}

/// The harness binary run in the repository root: (exit code, stdout + stderr).
fn run(args: &[&str]) -> (i32, String) {
    let (code, out, err) = common::harness(args);
    (code, out + &err)
}

#[test]
fn arm7_validates_draws_a_test_set_that_needs_avoidance_and_runs_the_baselines() {
    let dir = common::tmpdir("robots-cli");
    let scenario = "scenarios/robots/arm7/static.toml";
    let (code, out) = run(&["validate", scenario]);
    assert_eq!(code, 0, "{out}");
    assert!(out.contains("of env.episode.workspace"), "{out}");
    // docs/robots.md quotes this line as it is printed.
    let doc = std::fs::read_to_string(common::repo().join("docs/robots.md")).unwrap();
    assert!(
        doc.contains(out.trim()),
        "docs/robots.md should quote: {}",
        out.trim()
    );
    let set = dir.join("static.csv");
    let set_s = set.to_string_lossy().into_owned();
    let (code, out) = run(&[
        "testset",
        scenario,
        "--require-avoidance",
        "--n",
        "6",
        "--seed",
        "4501",
        "--out",
        &set_s,
    ]);
    assert_eq!(code, 0, "{out}");
    let runs = dir.join("runs").to_string_lossy().into_owned();
    let (code, out) = run(&[
        "eval",
        scenario,
        "--out",
        &runs,
        "--name",
        "arm7",
        "--no-figures",
        "-s",
        &format!("testset.file={set_s:?}"),
    ]);
    assert_eq!(code, 0, "{out}");
    let eps = common::episodes(&dir.join("runs/arm7"));
    assert_eq!(eps.len(), 1);
    let df = &eps[0].1;
    let ctrl = df.column("controller").unwrap().str().unwrap();
    let coll = df.column("collision").unwrap().bool().unwrap();
    let variant = df.column("variant").unwrap().str().unwrap();
    let mut seen = std::collections::BTreeSet::new();
    for i in 0..df.height() {
        let (c, v, hit) = (
            ctrl.get(i).unwrap(),
            variant.get(i).unwrap(),
            coll.get(i).unwrap(),
        );
        seen.insert(c.to_string());
        // Every episode needs avoidance: the straight line hits each obstacle, the planner none.
        if v == "with_obstacle" && c == "straight_line" {
            assert!(hit, "straight line row {i}");
        }
        if c == "rrt_connect" {
            assert!(!hit, "rrt_connect row {i}");
        }
    }
    let want: std::collections::BTreeSet<String> =
        ["potential_field", "rrt_connect", "straight_line"]
            .map(String::from)
            .into();
    assert_eq!(seen, want);
    assert!(df.column("self_collision").is_ok());
    // The job records which arm it loaded and which link pairs its self-collision check covers.
    let robot: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(
            dir.join("runs/arm7")
                .join(eps[0].0.parent().unwrap())
                .join("robot.json"),
        )
        .unwrap(),
    )
    .unwrap();
    assert_eq!(robot["robot"], "arm7");
    assert_eq!(robot["held_joints"]["finger_joint_right"], 0.02);
    assert!(!robot["self_collision_checked"]
        .as_array()
        .unwrap()
        .is_empty());
}

#[test]
fn a_test_set_goal_the_arm_cannot_reach_is_refused_with_its_row_point_and_ik_residual() {
    let dir = common::tmpdir("robots-unreachable");
    let set = dir.join("far.csv");
    let text =
        std::fs::read_to_string(common::repo().join("scenarios/robots/arm7/testsets/static.csv"))
            .unwrap();
    let mut lines: Vec<String> = text.lines().take(3).map(String::from).collect();
    // A goal 1.3 m straight above the base: with the tool pointing down its wrist would sit
    // 1.55 m up, beyond the 1.15 m the shoulder and elbow reach.
    let header: Vec<&str> = lines[0].split(',').collect();
    let col = |n: &str| header.iter().position(|h| *h == n).unwrap();
    let mut row: Vec<String> = lines[2].split(',').map(String::from).collect();
    row[col("goal_x")] = "0.0".into();
    row[col("goal_y")] = "0.0".into();
    row[col("goal_z")] = "1.3".into();
    lines[2] = row.join(",");
    std::fs::write(&set, lines.join("\n") + "\n").unwrap();
    let wide = "env.episode.workspace={min_m=[-0.7,-0.7,0.2],max_m=[0.7,0.7,1.35]}";
    let (code, out) = run(&[
        "validate",
        "scenarios/robots/arm7/static.toml",
        "-s",
        &format!("testset.file={:?}", set.to_string_lossy()),
        "-s",
        wide,
    ]);
    assert_eq!(code, 96, "{out}");
    assert!(
        out.contains("far.csv:3") && out.contains("goal_x/y/z") && out.contains("mm and"),
        "{out}"
    );
    // docs/robots.md quotes the refusal as it is printed.
    let quoted = out
        .split("far.csv:")
        .nth(1)
        .unwrap()
        .lines()
        .next()
        .unwrap();
    let doc = std::fs::read_to_string(common::repo().join("docs/robots.md")).unwrap();
    let doc = doc.split_whitespace().collect::<Vec<_>>().join(" ");
    assert!(
        doc.contains(quoted.trim_end_matches('`')),
        "docs/robots.md should quote: {quoted}"
    );
}

#[test]
fn arm7_with_mesh_colliders_steps_in_physics_mode_and_tracks_its_commands() {
    use agents::GoalEnv;
    let mut cfg = harness::config::EnvConfig::paper();
    cfg.robot.urdf = Some(arm7_urdf());
    cfg.robot.home_deg = ARM7_HOME_DEG.to_vec();
    cfg.robot.hold_joints = BTreeMap::from([("finger_joint_left".to_string(), 0.02)]);
    cfg.episode.workspace.min_m = [0.40, -0.34, 0.28];
    cfg.episode.workspace.max_m = [0.66, 0.34, 0.50];
    cfg.episode.obstacle_region.min_m = [0.51, -0.075, 0.40];
    cfg.episode.obstacle_region.max_m = [0.66, 0.075, 0.40];
    cfg.control.mode = harness::sim::SimMode::Physics;
    let mut env = harness::env::ReachAvoidEnv::new(cfg, 5).expect("arm7 in physics mode");
    env.reset(Some(3)).expect("reset");
    let start = env.record().tcp_m;
    for _ in 0..10 {
        env.step(&[0.0, 1.0, 0.0]).expect("step");
    }
    let end = env.record().tcp_m;
    // Ten steps of +y at 5 cm per step (clipped by the workspace): the multibody followed.
    assert!(end[1] - start[1] > 0.1, "{start:?} -> {end:?}");
}

#[test]
fn a_description_with_transmissions_gazebo_and_ros2_control_tags_loads() {
    let dir = common::tmpdir("robots-extra-tags");
    let (v, t) = cube(0.05);
    write_stl_binary(&dir.join("cube.stl"), &v, &t);
    let extra = r#"<material name="grey"><color rgba="0.5 0.5 0.5 1"/></material>
  <transmission name="t1"><type>transmission_interface/SimpleTransmission</type>
    <joint name="j1"><hardwareInterface>hardware_interface/PositionJointInterface</hardwareInterface></joint>
    <actuator name="m1"><mechanicalReduction>1</mechanicalReduction></actuator></transmission>
  <gazebo reference="link2"><material>Gazebo/Grey</material></gazebo>
  <ros2_control name="arm" type="system"><hardware><plugin>mock_components/GenericSystem</plugin></hardware>
    <joint name="j1"><command_interface name="position"/></joint></ros2_control>"#;
    let urdf = two_joint_urdf("cube.stl", "", extra).replace(
        r#"<axis xyz="0 0 1"/>"#,
        r#"<axis xyz="0 0 1"/><dynamics damping="0.1" friction="0"/><safety_controller k_velocity="10" soft_lower_limit="-2.9" soft_upper_limit="2.9"/>"#,
    );
    let m = load_in(&dir, &urdf, &LoadOptions::default()).expect("extra tags are ignored");
    assert_eq!(m.dof(), 2);
}

#[test]
fn an_eval_of_an_arm_with_a_missing_mesh_stops_before_any_job_with_exit_96() {
    let dir = common::tmpdir("robots-cli-missing");
    let urdf = std::fs::read_to_string(arm7_urdf())
        .unwrap()
        .replace("package://arm7/meshes/link3.stl", "meshes/link3-gone.stl");
    let file = dir.join("arm7-broken.urdf");
    std::fs::write(&file, urdf).unwrap();
    // The other meshes are found through package_paths; link3's relative path is not there.
    let scenario = dir.join("broken.toml");
    std::fs::write(
        &scenario,
        format!(
            "schema = 1\nextends = {:?}\nname = \"broken\"\n[env.robot]\nurdf = \"arm7-broken.urdf\"\n\
             package_paths = [{:?}]\n[testset]\ngenerate = {{ n = 3, seed = 1 }}\n",
            common::repo().join("scenarios/robots/arm7/common.toml"),
            common::repo().join("harness/robots"),
        ),
    )
    .unwrap();
    let runs = dir.join("runs");
    let (code, out) = run(&[
        "eval",
        &scenario.to_string_lossy(),
        "--out",
        &runs.to_string_lossy(),
    ]);
    assert_eq!(code, 96, "{out}");
    assert!(
        out.contains("env.robot") && out.contains("\"link3\"") && out.contains("link3-gone.stl"),
        "{out}"
    );
    assert!(
        !runs.exists() || common::episodes(&runs).is_empty(),
        "no job ran"
    );
}
