//! Agents read from checkpoints: a checkpoint kept at an evaluation of training, and the two
//! ways an ensemble of checkpoints acts (the mean of its actors, a vote of its critics).

use std::path::{Path, PathBuf};

use agents::policy::Policy;
use harness::control::agent::actor_and_critic;
use harness::control::ControllerSpec;
use harness::results::layout::{checkpoint_path, intermediate_checkpoint_path};
use harness::{runner, scenario};

/// A sweep display that shows nothing.
struct Quiet;
impl runner::Progress for Quiet {
    fn job_done(&self, _: usize, _: usize, _: &str, _: &str) {}
    fn job_status(&self, _: &str, _: &str) {}
    fn status_every(&self) -> std::time::Duration {
        std::time::Duration::from_secs(3600)
    }
}

/// A scenario with one tiny Agent#2 (`reach`), trained in well under a second.
const TINY_REACH: &str = r#"schema = 1
name = "keep"
[testset]
generate = { n = 1, seed = 1 }
[[agents]]
name = "reach"
env = { reward = { kind = "dtr" }, episode = { p_obs = 0.0 } }
train = { learning_starts = 20, batch_size = 8, eval_every = 60, eval_episodes = 1, log_every = 60, ddpg = { actor_hidden = [8], critic_hidden = [8] } }
[eval]
controllers = ["agent:reach"]
"#;

/// Trains the tiny agent of `file` for `steps` steps into `out/name`; its job folder.
fn train_tiny(file: &Path, out: &Path, name: &str, steps: i64) -> PathBuf {
    let over = [(
        "agents.reach.train.total_steps".to_string(),
        toml::Value::Integer(steps),
    )];
    let jobs = runner::plan(&[file.to_path_buf()], &over, out, name).expect("plan");
    runner::run(&jobs, 1, &Quiet).expect("run");
    let train = jobs
        .iter()
        .find(|j| matches!(j.kind, runner::JobKind::Train { .. }));
    train.expect("a train job").dir.clone()
}

#[test]
fn a_checkpoint_kept_at_an_evaluation_holds_the_networks_a_run_stopped_there_ends_with() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let file = tmp.path().join("keep.toml");
    let keep = TINY_REACH.replace(
        "name = \"reach\"\n",
        "name = \"reach\"\nkeep_checkpoints = true\n",
    );
    std::fs::write(&file, keep).expect("write scenario");
    let nets = |p: &Path| agents::checkpoint::load(p).expect("checkpoint").1;
    let long = train_tiny(&file, tmp.path(), "long", 180);
    let short = train_tiny(&file, tmp.path(), "short", 120);
    let kept = nets(&intermediate_checkpoint_path(&long, "reach", 120));
    assert_eq!(
        kept,
        nets(&checkpoint_path(&short, "reach")),
        "step 120 of 180 = 120 of 120"
    );
    assert_ne!(
        kept,
        nets(&checkpoint_path(&long, "reach")),
        "learning went on after it"
    );
    assert!(intermediate_checkpoint_path(&long, "reach", 60).exists());
    assert!(
        !intermediate_checkpoint_path(&long, "reach", 180).exists(),
        "the last step's networks are the final checkpoint, not kept twice"
    );
}

/// `TINY_REACH` written to `dir` and two checkpoints of it trained for 60 and 120 steps
/// (so that their actors differ): (scenario file, first, second).
fn two_tiny_members(dir: &Path) -> (PathBuf, PathBuf, PathBuf) {
    let file = dir.join("tiny.toml");
    std::fs::write(&file, TINY_REACH).expect("write scenario");
    let a = checkpoint_path(&train_tiny(&file, dir, "a", 60), "reach");
    let b = checkpoint_path(&train_tiny(&file, dir, "b", 120), "reach");
    (file, a, b)
}

#[test]
fn an_agent_with_an_ensemble_acts_with_the_mean_of_its_members_actors() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let (file, a, b) = two_tiny_members(tmp.path());
    let q = |p: &Path| format!("{:?}", p.display().to_string());
    let over = [
        (
            "agents.reach.checkpoint".to_string(),
            scenario::parse_value(&q(&a)),
        ),
        (
            "agents.reach.ensemble".to_string(),
            scenario::parse_value(&format!("[{}]", q(&b))),
        ),
    ];
    let sc = scenario::load(&file, &over).expect("scenario with an ensemble");
    let spec: ControllerSpec = "agent:reach".parse().expect("spec");
    let feed = Default::default();
    let mut both = sc
        .controller(&file, tmp.path(), &spec, &feed, 0)
        .expect("built");
    let obs: Vec<f32> = (0..sc.env.observation.layout().len)
        .map(|i| (i as f32 * 0.37).sin())
        .collect();
    let act = |p: &Path| {
        let mut pol = agents::policy::ActorPolicy::new(
            harness::control::process::load_actor(p).expect("actor"),
        );
        let mut out = [0.0f32; 3];
        pol.act(&obs, &mut out);
        out
    };
    let (xa, xb) = (act(&a), act(&b));
    let mut out = [0.0f32; 3];
    both.act(&obs, &mut out);
    let mean: Vec<f32> = xa.iter().zip(&xb).map(|(p, q)| 0.5 * (p + q)).collect();
    for (o, m) in out.iter().zip(&mean) {
        assert!((o - m).abs() < 1e-6, "{out:?} against the mean {mean:?}");
    }
    // Control: the members disagree, so the mean is neither of them.
    assert_ne!(xa, xb);
    assert_ne!(out, xa);
}

#[test]
fn an_agent_with_a_critic_vote_acts_with_the_proposal_its_critics_value_most_at_worst() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let (file, a, b) = two_tiny_members(tmp.path());
    let q = |p: &Path| format!("{:?}", p.display().to_string());
    let over = [
        ("agents.reach.checkpoint", q(&a)),
        ("agents.reach.ensemble", format!("[{}]", q(&b))),
        ("agents.reach.ensemble_vote", "\"critics_min\"".to_string()),
    ]
    .map(|(k, v)| (k.to_string(), scenario::parse_value(&v)));
    let sc = scenario::load(&file, &over).expect("scenario with a critic vote");
    let spec: ControllerSpec = "agent:reach".parse().expect("spec");
    let feed = Default::default();
    let mut vote = sc
        .controller(&file, tmp.path(), &spec, &feed, 0)
        .expect("built");
    let obs: Vec<f32> = (0..sc.env.observation.layout().len)
        .map(|i| (i as f32 * 0.37).cos())
        .collect();
    let nets = [
        actor_and_critic(&a).expect("a"),
        actor_and_critic(&b).expect("b"),
    ];
    let mut tape = agents::nn::Tape::default();
    let mut propose = |actor: &agents::nn::Mlp| {
        actor.forward(&obs, 1, &mut tape);
        tape.output().to_vec()
    };
    let (xa, xb) = (propose(&nets[0].0), propose(&nets[1].0));
    let mean: Vec<f32> = xa.iter().zip(&xb).map(|(p, q)| 0.5 * (p + q)).collect();
    let worst = |x: &[f32], tape: &mut agents::nn::Tape| {
        let input = [obs.as_slice(), x].concat();
        nets.iter()
            .map(|(_, critic)| {
                critic.forward(&input, 1, tape);
                tape.output()[0]
            })
            .fold(f32::INFINITY, f32::min)
    };
    let candidates = [xa.clone(), xb.clone(), mean.clone()];
    let scores: Vec<f32> = candidates.iter().map(|x| worst(x, &mut tape)).collect();
    let best = (0..3).fold(0, |b, i| if scores[i] > scores[b] { i } else { b });
    let mut out = [0.0f32; 3];
    vote.act(&obs, &mut out);
    assert_eq!(out.to_vec(), candidates[best], "scores {scores:?}");
    // Control: the proposals differ, so picking the wrong one would show.
    assert_ne!(xa, xb);
    assert_ne!(mean, xa);
}
