//! The reference driver of the external-process plugin protocol (`harness emulate driver`): it
//! wraps the simulator, so a run through the process backend can be compared with pure
//! simulation, and it is the worked example for `docs/plugins.md`.

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use std::io::{BufRead, Write};
use std::sync::Arc;

use crate::backend::sim::SimBackend;
use crate::backend::{Backend, BackendError, BackendState, EpisodeStart};
use crate::config::EnvConfig;
use crate::protocol::plugin::{Reply, Request, WireReading, WireState, WireTruth, VERSION};
use crate::sim::obstacle::ObstacleSpec;

fn wire(s: &BackendState) -> WireState {
    let q = s.tcp.rotation.quaternion();
    WireState {
        tcp_m: s.tcp.translation.vector.into(),
        tcp_xyzw: [q.i, q.j, q.k, q.w],
        vel_mps: s.vel_mps,
        q: s.q.clone(),
        truth: s.truth.map(|m| WireTruth {
            d_obs_m: m.d_obs_m,
            contact: m.contact,
            clearance_m: m.clearance_m,
            present: m.present,
            obstacle_vec_m: m.obstacle_vec_m,
        }),
        head: s.head.as_ref().map(|h| {
            h.iter()
                .map(|r| WireReading {
                    range_m: r.range_m,
                    status: r.status,
                    origin_m: r.origin_m,
                    direction: r.direction,
                })
                .collect()
        }),
        ik_err_m: s.ik_err_m,
        speed_limited: s.speed_limited,
    }
}

fn fail(why: impl Into<String>, episode: bool) -> Reply {
    Reply {
        ok: false,
        error: Some(why.into()),
        episode,
        ..Reply::default()
    }
}

fn answer(r: Result<BackendState, BackendError>, last: &mut Option<WireState>) -> Reply {
    match r {
        Ok(s) => {
            let w = wire(&s);
            *last = Some(w.clone());
            Reply {
                ok: true,
                state: Some(w),
                ..Reply::default()
            }
        }
        Err(BackendError::Episode(m)) => fail(m, true),
        Err(e) => fail(e.to_string(), false),
    }
}

/// `hello`: the simulator of the environment `env` (seeded with `seed`) and the reply; no
/// simulator when it cannot be built.
fn hello(env: serde_json::Value, seed: u64) -> (Option<SimBackend>, Reply) {
    let built = serde_json::from_value::<EnvConfig>(env)
        .map_err(|e| e.to_string())
        .and_then(|cfg| {
            let model = Arc::new(crate::config::load_robot(&cfg.robot).map_err(|e| e.to_string())?);
            let (home, _) =
                crate::config::home_and_tool(&cfg, &model).map_err(|e| e.to_string())?;
            SimBackend::new(&cfg, model, &home, seed).map_err(|e| e.to_string())
        });
    match built {
        Ok(b) => (
            Some(b),
            Reply {
                ok: true,
                version: Some(VERSION),
                name: Some("harness reference driver (simulator)".into()),
                ..Reply::default()
            },
        ),
        Err(e) => (
            None,
            fail(format!("cannot build the simulator: {e}"), false),
        ),
    }
}

/// Serves requests from `input` until `stop` or end of input; replies go to `output`.
pub fn serve(input: impl BufRead, mut output: impl Write) -> std::io::Result<()> {
    let mut sim: Option<SimBackend> = None;
    let mut tool = UnitQuaternion::identity();
    let mut last: Option<WireState> = None;
    for line in input.lines() {
        let line = line?;
        if line.trim().is_empty() {
            continue;
        }
        let mut stop = false;
        let reply = match serde_json::from_str::<Request>(&line) {
            Err(e) => fail(format!("malformed request: {e}"), false),
            Ok(Request::Hello { env, seed, .. }) => {
                let (built, reply) = hello(env, seed);
                sim = built.or(sim.take());
                reply
            }
            Ok(req) => match (&mut sim, req) {
                (None, _) => fail("hello first", false),
                (
                    Some(b),
                    Request::Reset {
                        start_m,
                        goal_m,
                        tool_xyzw: [x, y, z, w],
                        obstacles,
                        seed,
                    },
                ) => match serde_json::from_value::<Vec<ObstacleSpec>>(obstacles) {
                    Err(e) => fail(format!("obstacles: {e}"), true),
                    Ok(obstacles) => {
                        tool = UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z));
                        let r = seed.map_or(Ok(()), |s| b.reseed(s)).and_then(|()| {
                            b.reset(
                                &EpisodeStart {
                                    start_m,
                                    goal_m,
                                    obstacles,
                                },
                                &tool,
                            )
                        });
                        answer(r, &mut last)
                    }
                },
                (Some(b), Request::Step { target_m, .. }) => {
                    let [x, y, z] = target_m;
                    let pose = Isometry3::from_parts(Translation3::new(x, y, z), tool);
                    answer(b.step(&pose), &mut last)
                }
                (Some(_), Request::State) => Reply {
                    ok: last.is_some(),
                    state: last.clone(),
                    error: last.is_none().then(|| "no episode yet".into()),
                    ..Reply::default()
                },
                (Some(_), Request::Stop) => {
                    stop = true;
                    Reply {
                        ok: true,
                        ..Reply::default()
                    }
                }
                (Some(_), Request::Hello { .. }) => fail("hello was already handled", false),
            },
        };
        let text = serde_json::to_string(&reply).map_err(std::io::Error::other)?;
        writeln!(output, "{text}")?;
        output.flush()?;
        if stop {
            break;
        }
    }
    Ok(())
}
