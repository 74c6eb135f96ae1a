//! The hardware backends over loopback: the MXT packet layout, full episodes of the pretrained
//! two-agent system through the MELFA client and the controller emulator (and through the
//! process plugin) against the same episodes in pure simulation, injected faults that must stop
//! the run in bounded time with END and a message naming the fault, and the emulator's record of
//! every command it received staying within the limits.

mod common;
use common::repo;
use std::sync::Arc;
use std::time::{Duration, Instant};

use harness::backend::melfa::{Limits, MelfaBackend, MelfaConfig};
use harness::backend::process::{ProcessBackend, ProcessConfig};
use harness::backend::{Backend, BackendConfig, BackendKind, EpisodeStart};
use harness::config::{home_and_tool, load_robot, DObsSource};
use harness::control::learned::{two_agent as decision_block, TwoAgent};
use harness::control::Policy;
use harness::emulate::melfa::{Emulator, EmulatorConfig, EmulatorLog, Faults};
use harness::env::{EpisodeSpec, ReachAvoidEnv};
use harness::eval::{evaluate, EpisodeResult};
use harness::protocol::mxt::{self, data_type, offset, Dat, Packet, PACKET_LEN};
use harness::runner::Job;

/// The Table 2 eval jobs (cell 0 ground truth, cell 1 sensor head).
fn table2_jobs() -> Vec<Job> {
    let file = repo().join("scenarios/paper/table2.toml");
    harness::runner::plan(&[file], &[], &std::env::temp_dir(), "hw-test")
        .unwrap()
        .into_iter()
        .filter(|j| matches!(j.kind, harness::runner::JobKind::Eval))
        .collect()
}

/// The eval job of the Table 2 cell whose `d_obs` comes from `source`. Chosen by what it is,
/// not by its place in the plan: the plan is sorted by job id.
fn table2_job(source: DObsSource) -> Job {
    table2_jobs()
        .into_iter()
        .find(|j| j.scenario.env.observation.d_obs_source == source)
        .unwrap()
}

fn two_agent(job: &Job) -> TwoAgent {
    let actor = |name: &str| {
        let a = job.scenario.agents.iter().find(|a| a.name == name).unwrap();
        let path = a.checkpoint_file(&job.file).unwrap();
        let (_, nets) = agents::checkpoint::load(&path).unwrap();
        nets.into_iter().find(|(n, _)| n == "actor").unwrap().1
    };
    decision_block(
        job.scenario.decision,
        &job.scenario.env.observation.layout(),
        actor("avoid"),
        actor("reach"),
    )
}

fn episodes(job: &Job, ids: &[usize]) -> Vec<EpisodeSpec> {
    let all = job.scenario.episodes(&job.file).unwrap();
    ids.iter().map(|&i| all[i].clone()).collect()
}

fn emulator(job: &Job, faults: Faults, filter_s: f64) -> Emulator {
    let env = &job.scenario.env;
    let model = Arc::new(load_robot(&env.robot).unwrap());
    let (home, _) = home_and_tool(env, &model).unwrap();
    let melfa = MelfaConfig::default();
    let limits = Limits::new(&model, env, &melfa);
    Emulator::start(
        "127.0.0.1:0",
        EmulatorConfig {
            model,
            initial_q: home,
            period_s: melfa.period_s,
            realtime: false,
            filter_s,
            safety_box: limits.safety_box,
            cycle_speed_fraction: melfa.cycle_speed_fraction,
            faults,
            keep_moves: true,
        },
    )
    .unwrap()
}

fn melfa_cfg(emu: &Emulator) -> BackendConfig {
    BackendConfig {
        kind: BackendKind::Melfa,
        melfa: MelfaConfig {
            address: emu.addr().to_string(),
            ..MelfaConfig::default()
        },
        ..BackendConfig::default()
    }
}

fn run_with<B: Backend>(
    job: &Job,
    backend: B,
    eps: &[EpisodeSpec],
) -> Result<Vec<EpisodeResult>, agents::EnvError> {
    let env = &job.scenario.env;
    let model = Arc::new(load_robot(&env.robot).unwrap());
    let mut e = ReachAvoidEnv::with_backend(env.clone(), model, backend, job.seed).unwrap();
    let mut ctrl = two_agent(job);
    let r = evaluate(&mut e, eps, &mut ctrl as &mut dyn Policy);
    let _ = e.stop();
    r
}

fn run_melfa(
    job: &Job,
    cfg: &BackendConfig,
    eps: &[EpisodeSpec],
) -> Result<Vec<EpisodeResult>, agents::EnvError> {
    let env = &job.scenario.env;
    let model = Arc::new(load_robot(&env.robot).unwrap());
    let (home, _) = home_and_tool(env, &model).unwrap();
    let b = MelfaBackend::new(env, cfg, model, &home, job.seed).unwrap();
    run_with(job, b, eps)
}

fn run_sim(job: &Job, eps: &[EpisodeSpec]) -> Vec<EpisodeResult> {
    let mut e = ReachAvoidEnv::new(job.scenario.env.clone(), job.seed).unwrap();
    let mut ctrl = two_agent(job);
    evaluate(&mut e, eps, &mut ctrl as &mut dyn Policy).unwrap()
}

/// Every received target within the joint limits, the per-cycle limit and the safety box
/// (checked by the emulator's own code), and the session ended with END.
fn assert_safe(log: &EmulatorLog) {
    assert!(log.move_count > 0, "no motion reached the emulator");
    assert!(
        log.violations.is_empty(),
        "{} violations, first: {:?}",
        log.violations.len(),
        log.violations.first()
    );
    assert!(
        log.ends >= 1,
        "no END packet received ({} sessions, {} moves)",
        log.sessions,
        log.move_count
    );
}

#[test]
fn mxt_packet_fields_sit_at_the_documented_byte_offsets_and_round_trip() {
    let p = Packet {
        command: mxt::CMD_MOVE,
        send_type: data_type::JOINT,
        recv_type: data_type::FB_JOINT,
        dat: Dat::joints(&[0.1, -0.2, 1.5, 0.0, 1.25, -3.0]),
        send_io_type: 1,
        recv_io_type: 2,
        bit_top: 900,
        bit_mask: 0x00FF,
        io_data: 0x1234,
        tcount: 7,
        ccount: 0xA1B2_C3D4,
        recv_type_n: [data_type::JOINT, data_type::FJOINT, data_type::FB_POSE],
        dat_n: [
            Dat::joints(&[1.0; 6]),
            Dat::joints(&[2.0; 8]),
            Dat::pose(&mxt::Pose {
                xyzabc: [900.0, -10.5, 750.0, 2.5, 0.0, -1.0],
                l: [0.0, 0.0],
                sflg: [7, 0],
            }),
        ],
    };
    let b = p.encode();
    assert_eq!(b.len(), PACKET_LEN);
    assert_eq!(PACKET_LEN, 196);
    let u16_at = |o: usize| u16::from_le_bytes([b[o], b[o + 1]]);
    let f32_at = |o: usize| f32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]]);
    // Offsets as in the reference notes (robot-sensor-protocol.md §2.2), written out, not taken from
    // the module's constants.
    assert_eq!(u16_at(0), 1, "Command");
    assert_eq!(u16_at(2), 2, "SendType");
    assert_eq!(u16_at(4), 8, "RecvType");
    assert_eq!(u16_at(6), 0, "reserve");
    for (i, want) in [0.1f32, -0.2, 1.5, 0.0, 1.25, -3.0, 0.0, 0.0]
        .iter()
        .enumerate()
    {
        assert_eq!(f32_at(8 + 4 * i), *want, "dat j{}", i + 1);
    }
    assert_eq!(u16_at(48), 1, "SendIOType");
    assert_eq!(u16_at(50), 2, "RecvIOType");
    assert_eq!(u16_at(52), 900, "BitTop");
    assert_eq!(u16_at(54), 0x00FF, "BitMask");
    assert_eq!(u16_at(56), 0x1234, "IoData");
    assert_eq!(u16_at(58), 7, "TCount");
    assert_eq!(
        &b[60..64],
        &[0xD4, 0xC3, 0xB2, 0xA1],
        "CCount little-endian"
    );
    assert_eq!(u16_at(64), data_type::JOINT, "RecvType1");
    assert_eq!(u16_at(66), 0, "reserve1");
    assert_eq!(f32_at(68), 1.0, "dat1 j1");
    assert_eq!(u16_at(108), data_type::FJOINT, "RecvType2");
    assert_eq!(f32_at(112 + 28), 2.0, "dat2 j8");
    assert_eq!(u16_at(152), data_type::FB_POSE, "RecvType3");
    assert_eq!(f32_at(156), 900.0, "dat3 x (mm)");
    assert_eq!(f32_at(156 + 4), -10.5, "dat3 y");
    assert_eq!(f32_at(156 + 12), 2.5, "dat3 a (rad)");
    assert_eq!(
        u32::from_le_bytes([b[188], b[189], b[190], b[191]]),
        7,
        "dat3 sflg1"
    );
    assert_eq!(offset::DAT_N, [68, 112, 156]);
    assert_eq!(offset::CCOUNT, 60);
    // Round trip, and the typed views.
    let q = Packet::decode(&b).unwrap();
    assert_eq!(q, p);
    assert_eq!(q.monitor(data_type::FJOINT).unwrap().as_joints()[7], 2.0);
    assert_eq!(q.dat_n[2].as_pose().xyzabc[0], 900.0);
    // Rejected: other sizes, unknown commands, type numbers beyond FBKCUR.
    assert!(Packet::decode(&b[..195]).is_err());
    let mut bad = b;
    bad[0] = 2;
    assert!(Packet::decode(&bad).is_err());
    let mut bad = b;
    bad[108] = 12;
    assert!(Packet::decode(&bad).is_err());
    let mut end = b;
    end[0] = 255;
    assert_eq!(Packet::decode(&end).unwrap().command, mxt::CMD_END);
}

#[test]
fn an_episode_through_the_melfa_client_and_emulator_ends_within_1_mm_of_pure_simulation() {
    for job in table2_jobs() {
        // Episodes 0–2: obstacle episodes of the Table 2 points (Agent#1 acts in them).
        let eps = episodes(&job, &[0, 1, 2]);
        let sim = run_sim(&job, &eps);
        let emu = emulator(&job, Faults::default(), 0.0);
        let cfg = melfa_cfg(&emu);
        let hw = run_melfa(&job, &cfg, &eps).unwrap();
        let log = emu.stop();
        assert_safe(&log);
        for (a, b) in sim.iter().zip(&hw) {
            let d = (a.final_error_m - b.final_error_m).abs();
            assert!(
                d < 1e-3,
                "{} episode {}: sim e {:.3} mm, melfa e {:.3} mm",
                job.cell.id,
                a.id,
                a.final_error_m * 1e3,
                b.final_error_m * 1e3
            );
            assert_eq!(a.contact, b.contact);
        }
        assert!(
            hw.iter().any(|r| r.agent_steps[0] > 0),
            "Agent#1 never acted"
        );
    }
}

#[test]
fn with_the_mxt_filter_lag_the_episode_still_ends_within_1_mm_of_simulation() {
    let job = &table2_job(DObsSource::GroundTruth);
    let eps = episodes(job, &[0, 3]);
    let sim = run_sim(job, &eps);
    let emu = emulator(job, Faults::default(), 0.010);
    let hw = run_melfa(job, &melfa_cfg(&emu), &eps).unwrap();
    assert_safe(&emu.stop());
    for (a, b) in sim.iter().zip(&hw) {
        assert!(
            (a.final_error_m - b.final_error_m).abs() < 1e-3,
            "sim {} mm, melfa {} mm",
            a.final_error_m * 1e3,
            b.final_error_m * 1e3
        );
    }
}

#[test]
fn occasional_lost_and_duplicated_replies_are_absorbed_by_resending_the_same_target() {
    let job = &table2_job(DObsSource::GroundTruth);
    let eps = episodes(job, &[0]);
    let sim = run_sim(job, &eps);
    let emu = emulator(
        job,
        Faults {
            drop_every: 7,
            duplicate_every: 5,
            ..Faults::default()
        },
        0.0,
    );
    let cfg = melfa_cfg(&emu);
    let env = &job.scenario.env;
    let model = Arc::new(load_robot(&env.robot).unwrap());
    let (home, _) = home_and_tool(env, &model).unwrap();
    let b = MelfaBackend::new(env, &cfg, model.clone(), &home, job.seed).unwrap();
    let mut e = ReachAvoidEnv::with_backend(env.clone(), model, b, job.seed).unwrap();
    let mut ctrl = two_agent(job);
    let hw = evaluate(&mut e, &eps, &mut ctrl as &mut dyn Policy).unwrap();
    let stats = e.backend().link_stats().unwrap();
    e.stop().unwrap();
    let log = emu.stop();
    assert_safe(&log);
    assert!(log.dropped > 10, "{} dropped", log.dropped);
    // Every dropped reply was a loss, except possibly END's (END awaits no reply).
    assert!(
        stats.losses + 1 >= log.dropped,
        "{stats:?} vs {} dropped",
        log.dropped
    );
    assert!(stats.stale > 0, "duplicates must be discarded: {stats:?}");
    assert!((sim[0].final_error_m - hw[0].final_error_m).abs() < 1e-3);
}

/// Runs two episodes against an emulator with `faults`; returns the error text, the time from
/// the start to the error, and the emulator's log.
fn faulted_run(faults: Faults, melfa: MelfaConfig) -> (String, Duration, EmulatorLog) {
    let job = &table2_job(DObsSource::GroundTruth);
    let eps = episodes(job, &[0, 1]);
    let emu = emulator(job, faults, 0.0);
    let mut cfg = melfa_cfg(&emu);
    cfg.melfa = MelfaConfig {
        address: emu.addr().to_string(),
        ..melfa
    };
    let t0 = Instant::now();
    let r = run_melfa(job, &cfg, &eps);
    let took = t0.elapsed();
    // Give the END datagram time to arrive.
    std::thread::sleep(Duration::from_millis(100));
    let log = emu.stop();
    match r {
        Err(agents::EnvError::Fault(m)) => (m, took, log),
        other => panic!("expected a backend fault, got {:?}", other.map(|v| v.len())),
    }
}

#[test]
fn a_loss_burst_beyond_the_limit_stops_the_run_in_bounded_time_with_end() {
    let melfa = MelfaConfig {
        max_consecutive_losses: 20,
        recv_timeout_s: 0.01,
        ..MelfaConfig::default()
    };
    let (msg, took, log) = faulted_run(
        Faults {
            drop_from: 300,
            drop_count: 1000,
            ..Faults::default()
        },
        melfa,
    );
    assert!(
        msg.contains("link lost") && msg.contains("20 replies"),
        "{msg}"
    );
    assert_safe(&log);
    // Bound: 20 timeouts of 10 ms after the burst starts, plus the 300 cycles before it.
    assert!(took < Duration::from_secs(3), "took {took:?}");
}

#[test]
fn a_controller_that_stops_replying_stops_the_run_with_end_within_the_loss_bound() {
    let (msg, took, log) = faulted_run(
        Faults {
            stop_after: 400,
            ..Faults::default()
        },
        MelfaConfig::default(),
    );
    assert!(msg.contains("link lost"), "{msg}");
    assert_safe(&log);
    // Default bound: 100 × 14.2 ms = 1.42 s after the last reply.
    assert!(took < Duration::from_secs(4), "took {took:?}");
}

#[test]
fn a_corrupt_reply_stops_the_run_and_names_it() {
    let (msg, _, log) = faulted_run(
        Faults {
            corrupt_every: 250,
            ..Faults::default()
        },
        MelfaConfig::default(),
    );
    assert!(msg.contains("corrupt reply"), "{msg}");
    assert_safe(&log);
    assert!(
        log.move_count < 260,
        "stopped at the first corrupt reply: {}",
        log.move_count
    );
}

#[test]
fn a_target_outside_the_safety_box_is_never_sent() {
    let job = &table2_job(DObsSource::GroundTruth);
    let env = &job.scenario.env;
    let emu = emulator(job, Faults::default(), 0.0);
    let cfg = melfa_cfg(&emu);
    let model = Arc::new(load_robot(&env.robot).unwrap());
    let (home, tool) = home_and_tool(env, &model).unwrap();
    let mut b = MelfaBackend::new(env, &cfg, model, &home, job.seed).unwrap();
    let ep = &episodes(job, &[0])[0];
    let st = b
        .reset(
            &EpisodeStart {
                start_m: ep.start_m,
                goal_m: ep.goal_m,
                obstacles: vec![],
            },
            &tool,
        )
        .unwrap();
    // Bypassing the environment's workspace clip: 0.1 m above the workspace's top (0.9 m),
    // well beyond the 0.02 m margin, in steps the arm could otherwise make.
    let mut target = st.tcp;
    let mut err = None;
    for _ in 0..20 {
        target.translation.vector.z += 0.04;
        if let Err(e) = b.step(&target) {
            err = Some(e.to_string());
            break;
        }
    }
    let msg = err.expect("the backend must refuse");
    assert!(
        msg.contains("refused to send") && msg.contains("safety box"),
        "{msg}"
    );
    assert!(matches!(b.health(), harness::backend::Health::Faulted(_)));
    assert!(b.step(&target).is_err(), "no motion after a fault");
    drop(b);
    std::thread::sleep(Duration::from_millis(50));
    let log = emu.stop();
    assert_safe(&log);
    let max_z = log
        .moves
        .iter()
        .map(|m| {
            let model = load_robot(&env.robot).unwrap();
            model.fk(&m.q).translation.vector.z
        })
        .fold(f64::MIN, f64::max);
    assert!(max_z <= 0.92 + 1e-6, "a target reached z = {max_z} m");
}

#[test]
fn the_client_clamps_a_large_joint_step_to_the_per_cycle_limit_keeping_its_direction() {
    let job = &table2_job(DObsSource::GroundTruth);
    let env = &job.scenario.env;
    let model = load_robot(&env.robot).unwrap();
    let limits = Limits::new(&model, env, &MelfaConfig::default());
    let from = vec![0.0, 0.3, 1.6, 0.0, 1.2, 0.0];
    let to = vec![0.5, 0.2, 1.6, 0.1, 1.2, 0.0];
    let q = limits.clamp_cycle(&from, &to);
    let d: Vec<f64> = q.iter().zip(&from).map(|(a, b)| a - b).collect();
    let full: Vec<f64> = to.iter().zip(&from).map(|(a, b)| a - b).collect();
    let ratio = d[0] / full[0];
    assert!(ratio > 0.0 && ratio < 1.0);
    for i in 0..6 {
        assert!(
            (d[i] - full[i] * ratio).abs() < 1e-12,
            "direction changed at joint {i}"
        );
        assert!(d[i].abs() <= limits.cycle_step[i] + 1e-12);
    }
    assert!(
        limits.violation(&model, &from, &to).is_some(),
        "the unclamped step is refused"
    );
}

fn driver_cfg() -> BackendConfig {
    BackendConfig {
        kind: BackendKind::Process,
        process: ProcessConfig {
            command: vec![
                env!("CARGO_BIN_EXE_harness").into(),
                "emulate".into(),
                "driver".into(),
            ],
            timeout_s: 10.0,
        },
        ..BackendConfig::default()
    }
}

#[test]
fn the_process_plugin_runs_the_same_episodes_as_pure_simulation() {
    for job in table2_jobs() {
        let eps = episodes(&job, &[0, 1, 2]);
        let sim = run_sim(&job, &eps);
        let env = &job.scenario.env;
        let model = Arc::new(load_robot(&env.robot).unwrap());
        let b = ProcessBackend::new(env, &driver_cfg(), model).unwrap();
        let hw = run_with(&job, b, &eps).unwrap();
        for (a, b) in sim.iter().zip(&hw) {
            assert!(
                (a.final_error_m - b.final_error_m).abs() < 1e-3,
                "{} episode {}: sim {} mm, process {} mm",
                job.cell.id,
                a.id,
                a.final_error_m * 1e3,
                b.final_error_m * 1e3
            );
            assert_eq!(a.contact, b.contact);
        }
    }
}

#[test]
fn a_driver_that_exits_or_hangs_stops_the_run_with_a_fault_naming_it() {
    let job = &table2_job(DObsSource::GroundTruth);
    let eps = episodes(job, &[0]);
    let env = &job.scenario.env;
    for (command, want, timeout_s) in [
        (
            vec!["sh", "-c", "read line; exit 3"],
            "driver exited before answering `hello`",
            10.0,
        ),
        (
            vec!["sleep", "30"],
            "did not answer `hello` within 0.5 s",
            0.5,
        ),
        (
            vec!["sh", "-c", "read line; echo not-json; sleep 5"],
            "malformed reply to `hello`",
            10.0,
        ),
    ] {
        let mut cfg = driver_cfg();
        cfg.process.command = command.iter().map(|s| s.to_string()).collect();
        cfg.process.timeout_s = timeout_s;
        let model = Arc::new(load_robot(&env.robot).unwrap());
        let b = ProcessBackend::new(env, &cfg, model).unwrap();
        let t0 = Instant::now();
        match run_with(job, b, &eps) {
            Err(agents::EnvError::Fault(m)) => assert!(m.contains(want), "{m}"),
            other => panic!(
                "{command:?}: expected a fault, got {:?}",
                other.map(|v| v.len())
            ),
        }
        assert!(
            t0.elapsed() < Duration::from_secs(8),
            "{command:?} took {:?}",
            t0.elapsed()
        );
    }
}

mod head {
    use super::*;
    use harness::backend::head_link::{HeadLink, HeadLinkConfig, HeadLinkKind};
    use harness::backend::ObstacleSource;
    use harness::emulate::head::HeadStream;
    use harness::sim::obstacle::{ObstacleSpec, Scene, ShapeSpec};
    use harness::sim::tof::SensorHead;
    use std::sync::atomic::AtomicBool;

    /// A wide block (0.4 × 1.0 × 1.2 m) whose face towards the TCP is at x = `face_x` (m).
    fn wall(face_x: f64, y: f64) -> ObstacleSpec {
        ObstacleSpec {
            shape: ShapeSpec::Cuboid {
                size_m: [0.4, 1.0, 1.2],
            },
            position_m: [face_x + 0.2, y, 0.3],
            yaw_rad: 0.0,
            appear_step: 0,
            velocity_mps: [0.0; 3],
            move_steps: None,
            appear_after: None,
        }
    }

    /// A head stream over TCP looking from `tcp_m` at a wall whose face is `face_m` ahead in +x
    /// (no wall when `None`); returns the address and the stop flag.
    fn stream(
        env: &harness::config::EnvConfig,
        tcp_m: [f64; 3],
        face_m: Option<f64>,
        max_frames: u64,
        garbage_every: u64,
    ) -> (String, Arc<AtomicBool>) {
        let model = load_robot(&env.robot).unwrap();
        let (_, tool) = home_and_tool(env, &model).unwrap();
        let obstacles = face_m
            .map(|f| wall(tcp_m[0] + f, tcp_m[1]))
            .into_iter()
            .collect();
        let mut scene = Scene::new(obstacles);
        scene.update(0, 0.0);
        let mut s = HeadStream {
            head: SensorHead::new(env.sensor_head.clone(), 3).unwrap(),
            scene,
            tcp: nalgebra::Isometry3::from_parts(
                nalgebra::Translation3::new(tcp_m[0], tcp_m[1], tcp_m[2]),
                tool,
            ),
            rate_hz: 15.0,
            max_frames,
            garbage_every,
        };
        let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let addr = format!("tcp://{}", l.local_addr().unwrap());
        let stop = Arc::new(AtomicBool::new(false));
        let st = Arc::clone(&stop);
        std::thread::spawn(move || {
            if let Ok((mut sock, _)) = l.accept() {
                s.run(&mut sock, &st);
            }
        });
        (addr, stop)
    }

    /// The sensor-head cell of Table 2 on a real-obstacle MELFA backend reading `port`.
    fn run_real(
        port: &str,
        emu: &Emulator,
    ) -> (Result<Vec<EpisodeResult>, agents::EnvError>, Duration) {
        let job = &table2_job(DObsSource::SensorHead);
        let mut cfg = melfa_cfg(emu);
        cfg.obstacles = ObstacleSource::Real;
        cfg.head = HeadLinkConfig {
            kind: HeadLinkKind::Serial,
            port: port.into(),
            ..HeadLinkConfig::default()
        };
        let eps = episodes(job, &[0, 1]);
        let t0 = Instant::now();
        let r = run_melfa(job, &cfg, &eps);
        (r, t0.elapsed())
    }

    fn realtime_emulator() -> Emulator {
        let job = &table2_job(DObsSource::SensorHead);
        let env = &job.scenario.env;
        let model = Arc::new(load_robot(&env.robot).unwrap());
        let (home, _) = home_and_tool(env, &model).unwrap();
        let melfa = MelfaConfig::default();
        let limits = Limits::new(&model, env, &melfa);
        Emulator::start(
            "127.0.0.1:0",
            EmulatorConfig {
                model,
                initial_q: home,
                period_s: melfa.period_s,
                realtime: true,
                filter_s: 0.0,
                safety_box: limits.safety_box,
                cycle_speed_fraction: 1.0,
                faults: Faults::default(),
                keep_moves: true,
            },
        )
        .unwrap()
    }

    #[test]
    fn a_sensor_head_that_goes_silent_stops_the_run_as_stale_with_end() {
        let job = &table2_job(DObsSource::SensorHead);
        let start = episodes(job, &[0])[0].start_m;
        let (port, stop) = stream(&job.scenario.env, start, None, 5, 0);
        let emu = realtime_emulator();
        let (r, took) = run_real(&port, &emu);
        stop.store(true, std::sync::atomic::Ordering::SeqCst);
        std::thread::sleep(Duration::from_millis(100));
        let log = emu.stop();
        match r {
            Err(agents::EnvError::Fault(m)) => assert!(m.contains("stale"), "{m}"),
            other => panic!(
                "expected a stale-head fault, got {:?}",
                other.map(|v| v.len())
            ),
        }
        assert_safe(&log);
        // Five frames last 0.33 s, then 0.2 s (stale_after_s) plus at most one control step.
        assert!(took < Duration::from_secs(3), "took {took:?}");
    }

    #[test]
    fn a_reading_below_the_hard_clearance_is_an_emergency_stop_with_end() {
        let job = &table2_job(DObsSource::SensorHead);
        let start = episodes(job, &[0])[0].start_m;
        // The wall 0.085 m ahead of the TCP: the +x sensor (0.045 m off the axis) reads ~40 mm.
        let (port, stop) = stream(&job.scenario.env, start, Some(0.085), 0, 0);
        let emu = realtime_emulator();
        let (r, took) = run_real(&port, &emu);
        stop.store(true, std::sync::atomic::Ordering::SeqCst);
        std::thread::sleep(Duration::from_millis(100));
        let log = emu.stop();
        match r {
            Err(agents::EnvError::Fault(m)) => {
                assert!(
                    m.contains("emergency stop") && m.contains("hard clearance"),
                    "{m}"
                )
            }
            other => panic!(
                "expected an emergency stop, got {:?}",
                other.map(|v| v.len())
            ),
        }
        assert_safe(&log);
        assert!(took < Duration::from_secs(5), "took {took:?}");
    }

    #[test]
    fn the_head_link_resynchronises_after_garbage_on_a_pseudo_terminal() {
        let job = &table2_job(DObsSource::SensorHead);
        let env = &job.scenario.env;
        let (mut master, slave) = serialport::TTYPort::pair().unwrap();
        let path = serialport::SerialPort::name(&slave).unwrap();
        let start = episodes(job, &[0])[0].start_m;
        let model = load_robot(&env.robot).unwrap();
        let (_, tool) = home_and_tool(env, &model).unwrap();
        let tcp = nalgebra::Isometry3::from_parts(
            nalgebra::Translation3::new(start[0], start[1], start[2]),
            tool,
        );
        let mut scene = Scene::new(vec![wall(start[0] + 0.3, start[1])]);
        scene.update(0, 0.0);
        let mut s = HeadStream {
            head: SensorHead::new(env.sensor_head.clone(), 3).unwrap(),
            scene,
            tcp,
            rate_hz: 60.0,
            max_frames: 0,
            garbage_every: 2,
        };
        let stop = Arc::new(AtomicBool::new(false));
        let st = Arc::clone(&stop);
        let writer = std::thread::spawn(move || s.run(&mut master, &st));
        let mut link = HeadLink::new(
            &HeadLinkConfig {
                kind: HeadLinkKind::Serial,
                port: path,
                baud: 0,
                ..HeadLinkConfig::default()
            },
            &env.sensor_head,
        )
        .unwrap();
        for _ in 0..40 {
            std::thread::sleep(Duration::from_millis(10));
            link.poll().unwrap();
        }
        stop.store(true, std::sync::atomic::Ordering::SeqCst);
        let sent = writer.join().unwrap();
        let stats = link.stats();
        assert!(stats.frames >= 10, "{stats:?} of {sent} sent");
        assert!(
            stats.skipped_bytes > 0 || stats.rejected() > 0,
            "garbage was seen: {stats:?}"
        );
        // Each garbage burst costs at most the frame it precedes.
        assert!(stats.frames * 2 + 4 >= sent, "{stats:?} of {sent} sent");
        let r = link.readings(&tcp);
        assert_eq!(r.len(), 10);
        let (d, _) = link.nearest(&tcp).expect("the wall is seen");
        // The wall's face 0.3 m ahead of the TCP, the +x sensor 0.045 m off the axis.
        assert!((d - 0.255).abs() < 0.03, "nearest {d} m");
    }
}
