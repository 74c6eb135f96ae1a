//! `harness`: the command-line front end. A thin layer over the library.
//!
//! Exit codes: 0 ok; 96 configuration error (bad file, field or value); 101 a job failed while
//! running; 2 bad command line (clap); 1 anything else.

use anyhow::{Context, Result};
use clap::{Parser, Subcommand, ValueEnum};
use std::path::PathBuf;
use std::process::ExitCode;

use harness::env::config::{EnvConfig, SimMode};
use harness::env::ReachAvoidEnv;
use harness::eval::{evaluate, generate_testset, StraightLine};
use harness::table::{markdown, ErrorStats, Row};

/// Exit code for configuration errors.
const EXIT_CONFIG: u8 = 96;
/// Exit code for a job that failed while running.
const EXIT_RUN: u8 = 101;

#[derive(Parser)]
#[command(
    name = "harness",
    version,
    about = "Train, evaluate and benchmark reach-avoid agents for a 6-DOF arm (Lindner & Milecki 2022)."
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run the evaluation sweep. Without --env, the embedded defaults: the paper scenario, a
    /// 50-episode Algorithm-1 test set (seed 2022, obstacle appearing at step 5), the scripted
    /// straight-line baseline in kinematic and physics mode; prints a Table-1-style result.
    /// With --env, the file's environment in its own control.mode.
    Sweep {
        /// Environment TOML (tables robot, control, episode, reward, termination) replacing the defaults.
        #[arg(long)]
        env: Option<PathBuf>,
        /// Test-set seed.
        #[arg(long, default_value_t = 2022)]
        seed: u64,
        /// Episodes in the test set.
        #[arg(long, default_value_t = 50)]
        episodes: usize,
        /// Step at which the test obstacle appears.
        #[arg(long, default_value_t = 5)]
        appear_step: u32,
    },
    /// Benchmarks (JSON on stdout).
    Bench {
        #[command(subcommand)]
        what: BenchCmd,
    },
    /// Generate a fixed test set with Algorithm 1 as CSV (metres).
    Testset {
        /// Environment TOML; defaults to the paper scenario.
        #[arg(long)]
        env: Option<PathBuf>,
        /// Seed of the generator.
        #[arg(long, default_value_t = 2022)]
        seed: u64,
        /// Number of episodes.
        #[arg(long, default_value_t = 50)]
        n: usize,
        /// Step at which the obstacle appears.
        #[arg(long, default_value_t = 0)]
        appear_step: u32,
        /// Output file (written atomically); stdout when absent.
        #[arg(long)]
        out: Option<PathBuf>,
    },
}

#[derive(Clone, Copy, ValueEnum, PartialEq)]
enum ModeArg {
    Kinematic,
    Physics,
    All,
}

#[derive(Subcommand)]
enum BenchCmd {
    /// Environment steps per second, single thread, paper scenario, obstacle present, random actions.
    Env {
        /// Print JSON (the only format; accepted for symmetry with other tools).
        #[arg(long)]
        json: bool,
        /// Steps per repeat.
        #[arg(long, default_value_t = 20_000)]
        steps: u64,
        /// Repeats (the median is reported).
        #[arg(long, default_value_t = 5)]
        repeats: usize,
        /// Simulation mode(s).
        #[arg(long, value_enum, default_value_t = ModeArg::All)]
        mode: ModeArg,
        /// Environment TOML; defaults to the paper scenario.
        #[arg(long)]
        env: Option<PathBuf>,
    },
    /// The Table A1 DDPG update (batch 256, one thread) against the PyTorch reference, plus the
    /// machine's single-core sgemm peak.
    Learner {
        /// Print JSON.
        #[arg(long)]
        json: bool,
        /// Timed rounds (the median is reported).
        #[arg(long, default_value_t = 7)]
        rounds: usize,
        /// Updates per round.
        #[arg(long, default_value_t = 30)]
        iters: usize,
        /// The PyTorch reference script; skipped with a message when PyTorch is missing.
        #[arg(long, default_value = "../shared/bench/ddpg_update_torch.py")]
        torch_script: PathBuf,
    },
    /// Real training throughput: Agent#1 on the paper scenario, Table A1, one update per step.
    Train {
        /// Print JSON.
        #[arg(long)]
        json: bool,
        /// Environment steps.
        #[arg(long, default_value_t = 5_000)]
        steps: u64,
    },
    /// Our damped-least-squares IK against rapier's multibody IK on random workspace targets.
    Ik {
        /// Print JSON.
        #[arg(long)]
        json: bool,
        /// Number of targets.
        #[arg(long, default_value_t = 1000)]
        targets: usize,
    },
}

enum Failure {
    Config(anyhow::Error),
    Run(anyhow::Error),
}

fn load_env(path: &Option<PathBuf>) -> Result<EnvConfig, Failure> {
    match path {
        None => Ok(EnvConfig::paper()),
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("{}: cannot read", p.display()))
                .map_err(Failure::Config)?;
            EnvConfig::from_toml(&text)
                .map_err(|e| Failure::Config(anyhow::anyhow!("{}: {e}", p.display())))
        }
    }
}

fn write_atomic(path: &PathBuf, data: &str) -> Result<()> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, data).with_context(|| format!("{}: cannot write", tmp.display()))?;
    std::fs::rename(&tmp, path)
        .with_context(|| format!("{}: cannot rename into place", path.display()))?;
    Ok(())
}

fn run(cli: Cli) -> Result<(), Failure> {
    match cli.cmd {
        Cmd::Sweep {
            env,
            seed,
            episodes,
            appear_step,
        } => {
            let mut cfg = load_env(&env)?;
            cfg.episode.appear_step = appear_step;
            let set = generate_testset(&cfg, episodes, seed)
                .map_err(|e| Failure::Config(anyhow::anyhow!("test set: {e}")))?;
            println!(
                "test set: {} episodes from Algorithm 1 (seed {seed}), {} with the obstacle (appears at step {appear_step})",
                set.len(),
                set.iter().filter(|e| !e.obstacles.is_empty()).count()
            );
            let mut rows = Vec::new();
            let modes = match env {
                Some(_) => vec![cfg.control.mode],
                None => vec![SimMode::Kinematic, SimMode::Physics],
            };
            for mode in modes {
                let mut c = cfg.clone();
                c.control.mode = mode;
                let mut e = ReachAvoidEnv::new(c.clone(), seed)
                    .map_err(|e| Failure::Config(anyhow::anyhow!("{e}")))?;
                let t0 = std::time::Instant::now();
                let res = evaluate(
                    &mut e,
                    &set,
                    &mut StraightLine {
                        max_step_m: c.control.max_step_m as f32,
                    },
                )
                .map_err(|e| Failure::Run(anyhow::anyhow!("evaluation ({mode:?}): {e}")))?;
                let offs: Vec<[f64; 3]> = res.iter().map(|r| r.final_offset_m).collect();
                let Some(stats) = ErrorStats::from_offsets(&offs) else {
                    return Err(Failure::Config(anyhow::anyhow!(
                        "--episodes must be at least 1"
                    )));
                };
                let with_obs = res.iter().filter(|r| r.obstacle).count();
                eprintln!(
                    "{:?}: {} episodes in {:.2} s",
                    mode,
                    res.len(),
                    t0.elapsed().as_secs_f64()
                );
                rows.push(Row {
                    label: format!(
                        "scripted straight line, {} mode",
                        format!("{mode:?}").to_lowercase()
                    ),
                    stats,
                    success: Some(
                        res.iter().filter(|r| r.final_error_m < 0.01).count() as f64
                            / res.len() as f64,
                    ),
                    collisions: Some(res.iter().filter(|r| r.contact).count()),
                });
                let _ = with_obs;
            }
            println!("{}", markdown(&rows));
            println!("The learned two-agent system (DDPG + HER) replaces the scripted baseline once the learner lands; the baseline shows what avoidance must fix: its collisions.");
            Ok(())
        }
        Cmd::Bench { what } => match what {
            BenchCmd::Env {
                json: _,
                steps,
                repeats,
                mode,
                env,
            } => {
                let base = load_env(&env)?;
                let modes: Vec<SimMode> = match mode {
                    ModeArg::Kinematic => vec![SimMode::Kinematic],
                    ModeArg::Physics => vec![SimMode::Physics],
                    ModeArg::All => vec![SimMode::Kinematic, SimMode::Physics],
                };
                let mut out = Vec::new();
                for m in modes {
                    let b = harness::bench::bench_env(&base, m, steps, repeats.max(1), 7)
                        .map_err(|e| Failure::Run(anyhow::anyhow!("{e}")))?;
                    out.push(b);
                }
                let j = serde_json::json!({ "bench": "env", "threads": 1, "results": out });
                println!(
                    "{}",
                    serde_json::to_string_pretty(&j).map_err(|e| Failure::Run(e.into()))?
                );
                Ok(())
            }
            BenchCmd::Learner {
                json: _,
                rounds,
                iters,
                torch_script,
            } => {
                let b = harness::bench::bench_learner(rounds, iters, &torch_script);
                let j = serde_json::json!({ "bench": "learner", "threads": 1, "result": b });
                println!(
                    "{}",
                    serde_json::to_string_pretty(&j).map_err(|e| Failure::Run(e.into()))?
                );
                Ok(())
            }
            BenchCmd::Train { json: _, steps } => {
                let b = harness::bench::bench_train(steps, 3)
                    .map_err(|e| Failure::Run(anyhow::anyhow!("{e}")))?;
                let j = serde_json::json!({ "bench": "train", "threads": 1, "result": b });
                println!(
                    "{}",
                    serde_json::to_string_pretty(&j).map_err(|e| Failure::Run(e.into()))?
                );
                Ok(())
            }
            BenchCmd::Ik { json: _, targets } => {
                let b = harness::bench::bench_ik(targets, 11)
                    .map_err(|e| Failure::Run(anyhow::anyhow!("{e}")))?;
                let j = serde_json::json!({ "bench": "ik", "result": b });
                println!(
                    "{}",
                    serde_json::to_string_pretty(&j).map_err(|e| Failure::Run(e.into()))?
                );
                Ok(())
            }
        },
        Cmd::Testset {
            env,
            seed,
            n,
            appear_step,
            out,
        } => {
            let mut cfg = load_env(&env)?;
            cfg.episode.appear_step = appear_step;
            let set = generate_testset(&cfg, n, seed)
                .map_err(|e| Failure::Config(anyhow::anyhow!("{e}")))?;
            let mut csv = String::from("id,start_x,start_y,start_z,goal_x,goal_y,goal_z,obstacle_x,obstacle_y,obstacle_z,obstacle_present,appear_step\n");
            for (i, e) in set.iter().enumerate() {
                let (o, present, appear) = match e.obstacles.first() {
                    Some(o) => (o.position_m, 1, o.appear_step),
                    None => (cfg.episode.obstacle_region.min_m, 0, 0),
                };
                csv.push_str(&format!(
                    "{i},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{present},{appear}\n",
                    e.start_m[0], e.start_m[1], e.start_m[2], e.goal_m[0], e.goal_m[1], e.goal_m[2], o[0], o[1], o[2]
                ));
            }
            match out {
                Some(p) => write_atomic(&p, &csv).map_err(Failure::Run)?,
                None => print!("{csv}"),
            }
            Ok(())
        }
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure::Config(e)) => {
            eprintln!("configuration error: {e:#}");
            ExitCode::from(EXIT_CONFIG)
        }
        Err(Failure::Run(e)) => {
            eprintln!("job failed: {e:#}");
            ExitCode::from(EXIT_RUN)
        }
    }
}
