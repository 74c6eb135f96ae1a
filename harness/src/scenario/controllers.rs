//! What a scenario gives its controllers: the settings of `[decision]`, `[shield]`,
//! `[potential_field]`, `[rrt_connect]` and `[process_policy]`, and where each agent's policy
//! comes from. The controllers themselves are built in [`crate::control`].

use std::path::Path;

use super::Scenario;
use crate::control::agent::AgentSource;
use crate::control::{self, ControllerSpec, Policy};
use crate::results::layout::checkpoint_path;

impl Scenario {
    /// Where each `[[agents]]` entry's policy comes from: its process, its `checkpoint` (with
    /// its ensemble), or the checkpoint its train job wrote into `trained_dir`. Paths in the
    /// scenario are relative to its file `file`.
    pub fn agent_sources(&self, file: &Path, trained_dir: &Path) -> Vec<(String, AgentSource)> {
        self.agents
            .iter()
            .map(|a| {
                let source = match &a.process {
                    Some(argv) => AgentSource::Process(argv.clone()),
                    None => AgentSource::Checkpoints {
                        path: a
                            .checkpoint_file(file)
                            .unwrap_or_else(|| checkpoint_path(trained_dir, &a.name)),
                        members: a.ensemble_files(file),
                        vote: a.ensemble_vote,
                        margin: a.ensemble_vote_margin,
                    },
                };
                (a.name.clone(), source)
            })
            .collect()
    }

    /// The controller `spec` (an entry of `eval.controllers`) of this scenario, loaded from
    /// `file`; agents without a `checkpoint` are read from the train job folder `trained_dir`.
    /// Their actors must take the observation `env.observation` gives; the controller reads
    /// the observation [`ControllerSpec::observation_for`] gives, which its environment must
    /// write. `seed` seeds the controller's own draws (a planner's).
    pub fn controller(
        &self,
        file: &Path,
        trained_dir: &Path,
        spec: &ControllerSpec,
        feed: &control::rrt_connect::EpisodeFeed,
        seed: u64,
    ) -> Result<Box<dyn Policy>, String> {
        let agents = self.agent_sources(file, trained_dir);
        let agent_layout = self.env.observation.layout();
        let cwd = match file.parent() {
            Some(d) if !d.as_os_str().is_empty() => d,
            _ => Path::new("."),
        };
        let ctx = control::BuildContext {
            layout: spec.observation_for(&self.env.observation).layout(),
            max_step_m: self.env.control.max_step_m,
            control_dt_s: self.env.control.control_dt_s,
            decision: self.decision,
            shield: self.shield,
            potential_field: self.potential_field,
            rrt: self.rrt_connect,
            env: &self.env,
            feed: feed.clone(),
            seed,
            agents: &agents,
            agent_layout: &agent_layout,
            process: self.process_policy,
            cwd,
        };
        control::build(spec, &ctx)
    }
}
