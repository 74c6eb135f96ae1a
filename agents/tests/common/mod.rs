//! A small goal environment for the learner's tests: a point mass in a cube moving by
//! `0.05 m × a` per step towards a goal, with a sparse reward (−1 until within 0.05 m).

use agents::env::check_batch;
use agents::{EnvError, EnvSpec, GoalEnv, GoalObs, StepResult};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

pub struct PointEnv {
    pub half: f32,
    pub steps: u32,
    pub success: f32,
    rng: ChaCha8Rng,
    p: [f32; 3],
    g: [f32; 3],
    t: u32,
}

impl PointEnv {
    pub fn new(seed: u64) -> Self {
        Self {
            half: 0.3,
            steps: 25,
            success: 0.05,
            rng: ChaCha8Rng::seed_from_u64(seed),
            p: [0.0; 3],
            g: [0.0; 3],
            t: 0,
        }
    }
    fn obs(&self) -> GoalObs {
        GoalObs {
            observation: [self.p, self.g].concat(),
            achieved_goal: self.p.to_vec(),
            desired_goal: self.g.to_vec(),
        }
    }
}

impl GoalEnv for PointEnv {
    fn spec(&self) -> EnvSpec {
        EnvSpec {
            obs_dim: 6,
            goal_dim: 3,
            action_dim: 3,
            info_names: vec!["start_x"],
            desired_goal_offset: Some(3),
            goal_delta: None,
        }
    }
    fn reset(&mut self, seed: Option<u64>) -> Result<GoalObs, EnvError> {
        if let Some(s) = seed {
            self.rng = ChaCha8Rng::seed_from_u64(s);
        }
        let h = self.half;
        self.p = [0, 1, 2].map(|_| self.rng.random_range(-h..h));
        self.g = [0, 1, 2].map(|_| self.rng.random_range(-h..h));
        self.t = 0;
        Ok(self.obs())
    }
    fn step(&mut self, a: &[f32]) -> Result<StepResult, EnvError> {
        if a.len() != 3 || a.iter().any(|v| !v.is_finite()) {
            return Err(EnvError::InvalidAction(format!("{a:?}")));
        }
        let h = self.half;
        for (p, a) in self.p.iter_mut().zip(a) {
            *p = (*p + 0.05 * a.clamp(-1.0, 1.0)).clamp(-h, h);
        }
        self.t += 1;
        let obs = self.obs();
        let info = vec![0.0];
        let mut r = [0.0];
        self.compute_reward(&obs.achieved_goal, &obs.desired_goal, &info, &mut r)?;
        Ok(StepResult {
            obs,
            reward: r[0],
            terminated: false,
            truncated: self.t >= self.steps,
            info,
        })
    }
    fn compute_reward(
        &self,
        a: &[f32],
        d: &[f32],
        info: &[f32],
        out: &mut [f32],
    ) -> Result<(), EnvError> {
        check_batch(&self.spec(), a, d, info, out.len())?;
        for (b, r) in out.iter_mut().enumerate() {
            let dist = (0..3)
                .map(|i| (a[3 * b + i] - d[3 * b + i]).powi(2))
                .sum::<f32>()
                .sqrt();
            *r = if dist < self.success { 0.0 } else { -1.0 };
        }
        Ok(())
    }
    fn compute_terminated(
        &self,
        a: &[f32],
        d: &[f32],
        info: &[f32],
        out: &mut [bool],
    ) -> Result<(), EnvError> {
        check_batch(&self.spec(), a, d, info, out.len())?;
        out.fill(false);
        Ok(())
    }
}
