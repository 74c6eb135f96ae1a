//! The simulated VL53L1X sensor head and its serial frame: ranges and statuses against known
//! geometry, mixed-target averaging, the 15 Hz sample-and-hold, blindness to the robot, the
//! `d_obs` source switch in the environment, rings on other links and the head's arm distance,
//! and the frame decoder under garbage.

use agents::GoalEnv;
use harness::config::{load_robot, DObsSource, EnvConfig, HeadDistance, RobotConfig};
use harness::env::{EpisodeSpec, ReachAvoidEnv};
use harness::protocol::head_frame::{self, FrameDecoder, HeadFrame, RawReading};
use harness::sim::arm_distance_to_points;
use harness::sim::obstacle::{ObstacleSpec, Scene, ShapeSpec};
use harness::sim::tof::{
    ArmPose, BelowMin, SensorHead, SensorHeadConfig, SensorRing, STATUS_SIGNAL_FAIL,
};
use nalgebra::{Isometry3, Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A head without noise, offsets, dropouts or status-4 draws.
fn exact_head() -> SensorHeadConfig {
    SensorHeadConfig {
        noise_sigma0_m: 0.0,
        noise_slope: 0.0,
        offset_sigma_m: 0.0,
        p_dropout: 0.0,
        p_out_of_bounds: 0.0,
        rays: 64,
        ..SensorHeadConfig::default()
    }
}

/// A thin plate perpendicular to x whose near face is at `x_face`, covering `y_lo..y_hi` and z
/// ±1 m.
fn plate(x_face: f64, y_lo: f64, y_hi: f64) -> ObstacleSpec {
    ObstacleSpec {
        shape: ShapeSpec::Cuboid {
            size_m: [0.01, y_hi - y_lo, 2.0],
        },
        position_m: [x_face + 0.005, (y_lo + y_hi) / 2.0, 0.0],
        yaw_rad: 0.0,
        appear_step: 0,
        velocity_mps: [0.0; 3],
        move_steps: None,
        appear_after: None,
    }
}

/// The TCP passing the paper's cuboid at 0.15 m along +y.
fn passing_the_pillar() -> EpisodeSpec {
    EpisodeSpec {
        start_m: [0.8, -0.3, 0.75],
        goal_m: [0.8, 0.3, 0.75],
        obstacles: vec![ObstacleSpec {
            shape: ShapeSpec::paper_cuboid(),
            position_m: [0.95, 0.0, 0.6],
            ..plate(0.0, 0.0, 1.0)
        }],
    }
}

/// Sensor 0 of the default ring, with the TCP at the origin and identity orientation, sits at
/// (0.045, 0, −0.05) and looks along +x.
fn sensor0_aperture() -> f64 {
    0.045
}

/// The model's noise-free range for sensor 0 of `head` when each ray hits the plate chosen by
/// `which(ray)` (face x position), from the documented weighting w = ρ cos θ / r².
fn expected_range(head: &SensorHead, face_x: impl Fn(&Vector3<f64>) -> f64) -> f64 {
    let (mut sw, mut swr) = (0.0, 0.0);
    for d in head.ray_directions(0, &Isometry3::identity()) {
        let r = (face_x(&d) - sensor0_aperture()) / d.x; // plane x = face, ray from the aperture
        let cos_inc = d.x; // plate normal is −x
        let w = cos_inc / (r * r);
        sw += w;
        swr += w * r;
    }
    swr / sw
}

#[test]
fn a_sensor_facing_a_plane_reads_its_distance_within_the_noise_model() {
    for d in [0.1, 0.5, 1.2] {
        let scene = Scene::new(vec![plate(sensor0_aperture() + d, -2.0, 2.0)]);
        // Exact model: the cone-weighted range, to the millimetre.
        let mut head = SensorHead::new(exact_head(), 1).unwrap();
        let r = head.measure(&Isometry3::identity(), &scene)[0];
        let want = expected_range(&head, |_| sensor0_aperture() + d);
        assert_eq!(r.status, 0, "d = {d}");
        // Off-axis rays travel further: the mean over the 27° cone reads 1.4 % long.
        assert!(
            want > d && want < d * 1.015,
            "slanted rays read slightly long: {want}"
        );
        assert!(
            (f64::from(r.range_mm) * 1e-3 - want).abs() <= 0.0005 + 1e-9,
            "d = {d}: {r:?} want {want}"
        );
        // Default noise: mean = range + this sensor's offset, spread σ0 + k·d.
        let cfg = SensorHeadConfig {
            p_dropout: 0.0,
            p_out_of_bounds: 0.0,
            ..SensorHeadConfig::default()
        };
        let sigma = cfg.noise_sigma0_m + cfg.noise_slope * want;
        let mut head = SensorHead::new(cfg, 7).unwrap();
        let off = head.offsets_m()[0];
        let n = 400;
        let xs: Vec<f64> = (0..n)
            .map(|_| f64::from(head.measure(&Isometry3::identity(), &scene)[0].range_mm) * 1e-3)
            .collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let sd = (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt();
        assert!(
            (mean - (want + off)).abs() < 4.0 * sigma / (n as f64).sqrt() + 0.0005,
            "d = {d}: mean {mean} want {} (σ {sigma})",
            want + off
        );
        assert!(
            (sd / sigma - 1.0).abs() < 0.15,
            "d = {d}: spread {sd} want σ {sigma}"
        );
    }
}

#[test]
fn a_target_outside_every_cone_reads_no_target() {
    // A ball on the tool axis, 0.3 m beyond the TCP: the ring looks sideways, not ahead.
    let ball = ObstacleSpec {
        shape: ShapeSpec::Set {
            parts: vec![harness::sim::obstacle::PartSpec {
                offset_m: [0.0, 0.0, 0.0],
                shape: ShapeSpec::Cylinder {
                    radius_m: 0.05,
                    height_m: 0.05,
                },
            }],
        },
        position_m: [0.0, 0.0, 0.3],
        ..plate(0.0, 0.0, 1.0)
    };
    let scene = Scene::new(vec![ball]);
    let mut head = SensorHead::new(exact_head(), 1).unwrap();
    let r = head.measure(&Isometry3::identity(), &scene);
    assert!(
        r.iter()
            .all(|x| x.status == STATUS_SIGNAL_FAIL && x.range_mm == 8190),
        "{r:?}"
    );
    // Control: the same ball beside the head, in front of sensor 0, is seen by it.
    let beside = Scene::new(vec![ObstacleSpec {
        position_m: [0.3, 0.0, -0.05],
        ..scene.specs()[0].clone()
    }]);
    let r = head.measure(&Isometry3::identity(), &beside);
    assert_eq!(r[0].status, 0);
    assert!(
        (f64::from(r[0].range_mm) * 1e-3 - (0.25 - 0.045)).abs() < 0.01,
        "{:?}",
        r[0]
    );
    // And the delivered frame gives the host no d_obs for the first scene.
    head.reset(&Isometry3::identity(), &scene);
    assert!(head.nearest().is_none());
}

#[test]
fn a_target_closer_than_40_mm_reads_the_minimum_or_fails_as_configured() {
    let scene = Scene::new(vec![plate(sensor0_aperture() + 0.02, -2.0, 2.0)]);
    let mut head = SensorHead::new(exact_head(), 1).unwrap();
    let r = head.measure(&Isometry3::identity(), &scene)[0];
    assert_eq!(
        (r.range_mm, r.status),
        (40, 0),
        "clamped to the 40 mm minimum, valid"
    );
    let mut head = SensorHead::new(
        SensorHeadConfig {
            below_min: BelowMin::SignalFail,
            ..exact_head()
        },
        1,
    )
    .unwrap();
    let r = head.measure(&Isometry3::identity(), &scene)[0];
    assert_eq!((r.range_mm, r.status), (8190, STATUS_SIGNAL_FAIL));
}

#[test]
fn two_targets_in_one_cone_read_the_documented_weighted_mean() {
    // Near plate (0.2 m) over y > 1 mm, far plate (0.6 m) elsewhere: each fills about half the
    // cone of sensor 0.
    let (near, far) = (sensor0_aperture() + 0.2, sensor0_aperture() + 0.6);
    let scene = Scene::new(vec![plate(near, 0.001, 2.0), plate(far, -2.0, 2.0)]);
    let mut head = SensorHead::new(exact_head(), 1).unwrap();
    let r = f64::from(head.measure(&Isometry3::identity(), &scene)[0].range_mm) * 1e-3;
    let want = expected_range(&head, |d| {
        let y_at_near = d.y / d.x * (near - sensor0_aperture());
        if y_at_near >= 0.001 {
            near
        } else {
            far
        }
    });
    assert!((r - want).abs() <= 0.0005 + 1e-9, "read {r}, model {want}");
    // In between, pulled towards the near target (1/r² weights), and not the minimum.
    assert!(r > 0.2 + 0.02 && r < 0.4, "{r}");
}

#[test]
fn sampling_at_15_hz_holds_the_value_between_frames_and_delivers_after_the_latency() {
    // The plate approaches sensor 0 at 0.3 m/s; control runs at 100 Hz.
    let mut spec = plate(sensor0_aperture() + 0.8, -2.0, 2.0);
    spec.velocity_mps = [-0.3, 0.0, 0.0];
    let mut scene = Scene::new(vec![spec]);
    let cfg = exact_head();
    let latency = cfg.latency_s;
    let mut head = SensorHead::new(cfg, 1).unwrap();
    let tcp = Isometry3::identity();
    let dt = 0.01;
    head.reset(&tcp, &scene);
    let mut values = vec![head.readings()[0].range_m];
    let mut delivered_at = vec![];
    for k in 0..100u32 {
        let t0 = f64::from(k) * dt;
        head.sample_due(t0, t0 + dt, &tcp, &scene);
        scene.update(k + 1, dt);
        let before = head.frames_delivered();
        head.deliver(t0 + dt);
        if head.frames_delivered() > before {
            delivered_at.push(k + 1);
        }
        values.push(head.readings()[0].range_m);
    }
    // Frames j = 1, 2, … are sampled at j/15 s and arrive `latency` later.
    let want: Vec<u32> = (1..)
        .map(|j| f64::from(j) / 15.0 + latency)
        .take_while(|t| *t <= 1.0 + 1e-9)
        .map(|t| (t / dt - 1e-9).ceil() as u32)
        .collect();
    assert_eq!(delivered_at, want);
    // Between deliveries the value is held; at each delivery it is the distance at the sample.
    for k in 1..values.len() {
        if !delivered_at.contains(&(k as u32)) {
            assert_eq!(values[k], values[k - 1], "step {k} changed without a frame");
        }
    }
    for (j, &k) in delivered_at.iter().enumerate() {
        let ts = (j + 1) as f64 / 15.0;
        let step_before = (ts / dt + 1e-9).floor(); // the latest simulated state at or before ts
        let d = 0.8 - 0.3 * step_before * dt;
        let want = expected_range(&head, |_| sensor0_aperture() + d);
        assert!(
            (values[k as usize] - want).abs() < 0.0006,
            "frame {j}: {} vs {want}",
            values[k as usize]
        );
    }
}

#[test]
fn the_head_never_sees_the_arms_own_links() {
    let mut cfg = EnvConfig::paper();
    cfg.observation.d_obs_source = DObsSource::SensorHead;
    cfg.sensor_head = exact_head();
    let mut env = ReachAvoidEnv::new(cfg, 3).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut link_in_view = 0;
    for _ in 0..20 {
        let start = [
            rng.random_range(0.7..1.05),
            rng.random_range(-0.45..0.45),
            rng.random_range(0.6..0.9),
        ];
        env.reset_to(EpisodeSpec {
            start_m: start,
            goal_m: [0.9, 0.0, 0.75],
            obstacles: vec![],
        })
        .unwrap();
        for _ in 0..10 {
            let a: [f32; 3] = [0, 1, 2].map(|_| rng.random_range(-1.0..1.0));
            env.step(&a).unwrap();
            let head = env.sensor_head().unwrap();
            let tcp = *env.arm().tcp();
            // Would a ray hit one of the arm's own colliders (other than the head itself)?
            for i in 0..head.count() {
                let (o, _) = head.sensor_pose(i, &tcp);
                for d in head.ray_directions(i, &tcp) {
                    let ray = parry3d::query::Ray::new(
                        parry3d::math::Vector::new(o.x as f32, o.y as f32, o.z as f32),
                        parry3d::math::Vector::new(d.x as f32, d.y as f32, d.z as f32),
                    );
                    let model = env.arm().model();
                    for (s, pose) in model.shapes.iter().zip(env.arm().link_poses()) {
                        if s.link != "link6" && s.shape.cast_ray(pose, &ray, 3.6, false).is_some() {
                            link_in_view += 1;
                        }
                    }
                }
            }
            let r = env.record();
            assert!(
                r.head.iter().all(|x| x.status == STATUS_SIGNAL_FAIL),
                "{:?}",
                r.head
            );
            assert_eq!(r.meas.d_obs_m, env.config().absent_distance_m);
        }
    }
    assert!(
        link_in_view > 0,
        "the check needs poses where links lie inside a cone"
    );
}

#[test]
fn the_sensor_head_source_feeds_observation_and_keeps_ground_truth_in_the_record() {
    let mut cfg = EnvConfig::paper();
    cfg.observation.d_obs_source = DObsSource::SensorHead;
    cfg.observation.obstacle_vector = true;
    let episode = passing_the_pillar();
    let run = |seed: u64| {
        let mut env = ReachAvoidEnv::new(cfg.clone(), seed).unwrap();
        let mut obs = env.reset_to(episode.clone()).unwrap();
        let mut trace = vec![];
        let mut seen = 0;
        for _ in 0..30 {
            let r = env.record();
            let usable: Vec<f64> = r
                .head
                .iter()
                .filter(|h| h.usable(1.5))
                .map(|h| h.range_m)
                .collect();
            match usable.iter().copied().reduce(f64::min) {
                Some(m) => {
                    seen += 1;
                    assert_eq!(obs.observation[9], m as f32);
                    assert!(obs.observation[11..14].iter().any(|v| *v != 0.0));
                }
                None => assert_eq!(obs.observation[9], 1.5),
            }
            // Ground truth is kept beside it.
            let truth = env
                .scene()
                .unwrap()
                .distance_to_point(&Vector3::from(r.tcp_m))
                .unwrap();
            assert!((r.d_obs_truth_m - truth).abs() < 1e-6);
            trace.push((
                obs.observation[9],
                r.head.iter().map(|h| h.range_m).collect::<Vec<_>>(),
            ));
            obs = env.step(&[0.0, 1.0, 0.0]).unwrap().obs;
        }
        assert!(seen > 3, "the head sees the pillar while passing it");
        trace
    };
    assert_eq!(run(1), run(1), "same seed, same readings");
    assert_ne!(run(1), run(2), "another seed draws other noise");
}

#[test]
fn the_frame_decoder_round_trips_frames_fed_in_any_chunks() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let frames: Vec<HeadFrame> = (0..200u16)
        .map(|seq| HeadFrame {
            seq,
            time_us: rng.random(),
            readings: (0..rng.random_range(1..=32))
                .map(|_| RawReading {
                    range_mm: rng.random(),
                    status: rng.random(),
                })
                .collect(),
        })
        .collect();
    let mut bytes = vec![];
    for f in &frames {
        head_frame::encode(f, &mut bytes).unwrap();
    }
    let mut dec = FrameDecoder::new();
    let mut got = vec![];
    let mut i = 0;
    while i < bytes.len() {
        let n = rng.random_range(1..=50).min(bytes.len() - i);
        got.extend(dec.push(&bytes[i..i + n]));
        i += n;
    }
    assert_eq!(got, frames);
    let s = dec.stats();
    assert_eq!(
        (s.frames, s.rejected(), s.skipped_bytes, s.lost_frames),
        (200, 0, 0, 0)
    );
}

#[test]
fn the_frame_decoder_rejects_corrupted_frames_and_resynchronises_after_garbage() {
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let frame = |seq: u16| HeadFrame {
        seq,
        time_us: u32::from(seq) * 66_667,
        readings: (0..10)
            .map(|i| RawReading {
                range_mm: 100 + i,
                status: 0,
            })
            .collect(),
    };
    let mut stream = vec![];
    let mut sent_good = vec![];
    let mut corrupted = 0;
    for seq in 0..300u16 {
        let mut b = vec![];
        head_frame::encode(&frame(seq), &mut b).unwrap();
        match rng.random_range(0..5) {
            0 => {
                // One flipped bit anywhere after the sync: CRC-16 catches every single-bit error.
                let at = rng.random_range(2..b.len());
                b[at] ^= 1 << rng.random_range(0..8);
                corrupted += 1;
            }
            1 => {
                // Truncated: the frame is cut short and the next one follows.
                b.truncate(rng.random_range(1..b.len()));
                corrupted += 1;
            }
            2 => {
                // Garbage before the frame (may contain sync bytes).
                let n = rng.random_range(1..40);
                stream.extend((0..n).map(|_| {
                    if rng.random_bool(0.2) {
                        0xA5
                    } else {
                        rng.random()
                    }
                }));
                sent_good.push(frame(seq));
            }
            _ => sent_good.push(frame(seq)),
        }
        stream.extend_from_slice(&b);
    }
    let mut dec = FrameDecoder::expecting(10);
    let mut got = vec![];
    for chunk in stream.chunks(7) {
        got.extend(dec.push(chunk));
    }
    // Every intact frame comes through, in order; nothing corrupted does.
    assert_eq!(got, sent_good);
    let s = dec.stats();
    assert_eq!(s.frames as usize, sent_good.len());
    let (first, last) = (sent_good[0].seq, sent_good[sent_good.len() - 1].seq);
    let lost_between = usize::from(last - first) + 1 - sent_good.len();
    assert!(corrupted >= lost_between && lost_between > 50);
    assert_eq!(
        s.lost_frames as usize, lost_between,
        "sequence gaps count the lost frames"
    );
    assert!(s.rejected() > 0 && s.skipped_bytes > 0);
}

#[test]
fn the_frame_decoder_survives_random_bytes_without_panicking() {
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let mut dec = FrameDecoder::new();
    let mut n = 0;
    for _ in 0..2000 {
        let len = rng.random_range(0..200);
        let junk: Vec<u8> = (0..len)
            .map(|_| match rng.random_range(0..4) {
                0 => 0xA5,
                1 => 0x5A,
                2 => 1,
                _ => rng.random(),
            })
            .collect();
        n += dec.push(&junk).len();
    }
    // A random 16-bit CRC match is possible but must be rare.
    assert!(n < 5, "{n} frames decoded from noise");
    // The decoder still works afterwards.
    let mut b = vec![];
    head_frame::encode(
        &HeadFrame {
            seq: 1,
            time_us: 2,
            readings: vec![RawReading {
                range_mm: 3,
                status: 0,
            }],
        },
        &mut b,
    )
    .unwrap();
    let mut tail = dec.push(&b);
    tail.extend(dec.push(&[0u8; 120]));
    assert!(tail.iter().any(|f| f.seq == 1 && f.time_us == 2));
}

#[test]
fn invalid_sensor_head_settings_name_the_field() {
    let mut cfg = EnvConfig::paper();
    cfg.sensor_head.count = 0;
    let e = cfg.validate().unwrap_err();
    assert_eq!(e.field, "sensor_head.count");
    let mut cfg = EnvConfig::paper();
    cfg.sensor_head.fov_deg = 200.0;
    assert_eq!(cfg.validate().unwrap_err().field, "sensor_head.fov_deg");
    let mut cfg = EnvConfig::paper();
    cfg.sensor_head.offsets_m = Some(vec![0.0; 3]);
    assert_eq!(cfg.validate().unwrap_err().field, "sensor_head.offsets_m");
}

/// The RV-12SDL's forearm ring of the experiments: 8 sensors on the capsule's surface.
fn forearm_ring() -> SensorRing {
    SensorRing {
        link: "link4".into(),
        count: 8,
        radius_m: 0.06,
        offset_m: 0.33,
        first_azimuth_deg: 0.0,
        tilt_deg: 0.0,
    }
}

#[test]
fn a_forearm_ring_sees_a_block_beside_the_forearm_that_the_wrist_ring_cannot() {
    let model = load_robot(&RobotConfig::default()).unwrap();
    let q = [0.0, 0.0, 90f64.to_radians(), 0.0, 90f64.to_radians(), 0.0];
    let mut chain = Vec::new();
    model.frames(&q, &mut chain);
    let tcp = model.fk(&q);
    let mut cfg = exact_head();
    cfg.rings = vec![forearm_ring()];
    let mut head = SensorHead::on_arm(cfg.clone(), 0, &model).unwrap();
    assert_eq!(head.count(), 18);
    let at = ArmPose {
        tcp: &tcp,
        chain: &chain,
    };
    // A 6 cm cube 0.25 m out along the ring's first sensor axis, beside the forearm's middle.
    let (aperture, axis) = head.sensor_pose(10, at);
    let (lf, local) = model.link_frames["link4"];
    let on_axis = chain[lf] * local * Point3::new(0.06, 0.0, 0.33);
    assert!(
        (aperture - on_axis).norm() < 1e-9,
        "sensor 10 sits on the forearm ring"
    );
    let centre = aperture + axis * 0.28;
    let scene = Scene::new(vec![ObstacleSpec {
        shape: ShapeSpec::Cuboid {
            size_m: [0.06, 0.06, 0.06],
        },
        position_m: centre.coords.into(),
        ..plate(0.0, 0.0, 1.0)
    }]);
    let r = head.measure(at, &scene);
    assert!(
        r[..10].iter().all(|x| x.status == STATUS_SIGNAL_FAIL),
        "the wrist ring does not see the block: {:?}",
        &r[..10]
    );
    let range = f64::from(r[10].range_mm) * 1e-3;
    assert!(
        r[10].status == 0 && (0.2..0.27).contains(&range),
        "the forearm sensor facing the block reads its near face (0.25 m along the axis, the \
         face not quite square to every ray): {:?}",
        r[10]
    );
    // The wrist head alone, the paper's, sees nothing.
    let mut wrist = SensorHead::new(exact_head(), 0).unwrap();
    assert!(wrist
        .measure(&tcp, &scene)
        .iter()
        .all(|x| x.status == STATUS_SIGNAL_FAIL));
}

#[test]
fn a_ring_on_an_unknown_link_or_without_the_arm_is_refused_naming_the_ring() {
    let model = load_robot(&RobotConfig::default()).unwrap();
    let mut cfg = exact_head();
    cfg.rings = vec![
        forearm_ring(),
        SensorRing {
            link: "link9".into(),
            ..forearm_ring()
        },
    ];
    let e = SensorHead::on_arm(cfg.clone(), 0, &model).err().unwrap();
    // The field's whole path below the environment, as every configuration error names it.
    assert_eq!(e.field, "sensor_head.rings[1].link");
    assert!(e.expected.contains("link4"), "{e}");
    let e = SensorHead::new(cfg.clone(), 0).err().unwrap();
    assert_eq!(e.field, "sensor_head.rings[0].link");
    cfg.rings[1].count = 0;
    assert_eq!(
        cfg.validate().unwrap_err().field,
        "sensor_head.rings[1].count"
    );
    cfg.rings[1].count = 30;
    assert_eq!(
        cfg.validate().unwrap_err().field,
        "sensor_head.count",
        "more than a frame carries"
    );
    // Through the environment: the scenario's field.
    let mut env_cfg = EnvConfig::paper();
    env_cfg.observation.d_obs_source = DObsSource::SensorHead;
    env_cfg.sensor_head.rings = vec![SensorRing {
        link: "forearm".into(),
        ..forearm_ring()
    }];
    let e = ReachAvoidEnv::new(env_cfg, 1).err().unwrap().to_string();
    assert!(e.contains("sensor_head.rings[0].link"), "{e}");
}

/// The paper's environment with the exact head read as the arm's distance.
fn head_as_arm_distance() -> EnvConfig {
    let mut cfg = EnvConfig::paper();
    cfg.observation.d_obs_source = DObsSource::SensorHead;
    cfg.sensor_head = exact_head();
    cfg.observation.head_distance = HeadDistance::Arm;
    cfg
}

#[test]
fn the_head_as_arm_distance_reads_the_arms_clearance_of_the_points_the_readings_imply() {
    let cfg = head_as_arm_distance();
    let episode = passing_the_pillar();
    let mut env = ReachAvoidEnv::new(cfg, 1).unwrap();
    let model = load_robot(&RobotConfig::default()).unwrap();
    let mut obs = env.reset_to(episode).unwrap();
    let (mut seen, mut closer) = (0, 0);
    for _ in 0..30 {
        let r = env.record();
        let usable: Vec<_> = r.head.iter().filter(|h| h.usable(1.5)).collect();
        if let Some(min_range) = usable.iter().map(|h| h.range_m).reduce(f64::min) {
            seen += 1;
            let (d, _) =
                arm_distance_to_points(&model, &r.q, usable.iter().map(|h| h.point_m())).unwrap();
            assert!((f64::from(obs.observation[9]) - d).abs() < 1e-6);
            // Each aperture sits on the head's collider, so at the sampled pose a point is no
            // farther from the arm than from its sensor; the held reading is up to two
            // periods old (0.05 m a period), and the arm may have moved away since.
            assert!(d <= min_range + 0.1, "{d} > {min_range}");
            closer += usize::from(d < min_range - 0.01);
        } else {
            assert_eq!(obs.observation[9], 1.5);
        }
        obs = env.step(&[0.0, 1.0, 0.0]).unwrap().obs;
    }
    assert!(seen > 3, "the head sees the pillar while passing it");
    assert!(
        closer > 0,
        "some point is closer to another link than to its sensor"
    );
}

#[test]
fn the_head_memory_keeps_the_points_seen_within_its_time_and_reads_the_arms_distance_to_them() {
    let mut cfg = head_as_arm_distance();
    cfg.observation.head_memory_s = 0.3;
    let dt = cfg.control.control_dt_s;
    let mut env = ReachAvoidEnv::new(cfg.clone(), 1).unwrap();
    let model = load_robot(&RobotConfig::default()).unwrap();
    let mut obs = env.reset_to(passing_the_pillar()).unwrap();
    let mut seen: Vec<(u32, [f64; 3])> = Vec::new();
    let mut remembered = 0;
    for _ in 0..30 {
        let r = env.record();
        let now: Vec<[f64; 3]> = r
            .head
            .iter()
            .filter(|h| h.usable(1.5))
            .map(|h| h.point_m())
            .collect();
        seen.retain(|(t, _)| f64::from(r.t) * dt - f64::from(*t) * dt <= 0.3);
        seen.extend(now.iter().map(|p| (r.t, *p)));
        let expected = arm_distance_to_points(&model, &r.q, seen.iter().map(|(_, p)| *p))
            .map_or(1.5, |(d, _)| d.min(1.5));
        assert!(
            (f64::from(obs.observation[9]) - expected).abs() < 1e-6,
            "step {}: {} against {expected}",
            r.t,
            obs.observation[9]
        );
        let now_d = arm_distance_to_points(&model, &r.q, now.iter().copied()).map_or(1.5, |n| n.0);
        remembered += usize::from(expected < now_d - 1e-3);
        obs = env.step(&[0.0, 1.0, 0.0]).unwrap().obs;
    }
    assert!(
        remembered > 0,
        "a point seen earlier is closer to the arm than any seen now"
    );
    cfg.observation.head_memory_s = -0.1;
    let e = ReachAvoidEnv::new(cfg, 1).err().unwrap().to_string();
    assert!(e.contains("observation.head_memory_s"), "{e}");
}

#[test]
fn the_distance_of_points_to_the_arm_is_measured_to_the_nearest_collider() {
    let model = load_robot(&RobotConfig::default()).unwrap();
    let q = [0.0; 6];
    let mut chain = Vec::new();
    model.frames(&q, &mut chain);
    // Arm straight up: the forearm capsule (radius 0.06) runs up the z axis of link4's frame.
    let (lf, local) = model.link_frames["link4"];
    let f = chain[lf] * local;
    let beside = f * Point3::new(0.26, 0.0, 0.33);
    let far = f * Point3::new(0.9, 0.0, 0.33);
    let (d, p) =
        arm_distance_to_points(&model, &q, [far.coords.into(), beside.coords.into()]).unwrap();
    assert!((d - 0.2).abs() < 1e-4, "{d}");
    assert_eq!(p, <[f64; 3]>::from(beside.coords));
    assert!(arm_distance_to_points(&model, &q, []).is_none());
}
