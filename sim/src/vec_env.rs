//! `VecEnv`: K environments stepped together over flat `f32` buffers, with
//! auto-reset — the unit of work of an actor process.
//!
//! Layout (row `i` belongs to env `i`): `obs` is `K × obs_dim`, actions are
//! `K × act_dim`, and `rewards`, `terminated`, `truncated`, `outcomes` have one
//! entry per env. When env `i` finishes an episode in a step, it is reset at once
//! (continuing its own random stream), so `obs` row `i` already holds the first
//! observation of the next episode; the observation the finished episode ended
//! in is kept in `next_obs` row `i`. `next_obs` always holds the `s'` of the step
//! just taken (equal to `obs` for envs that did not finish), so a learner builds
//! its transitions `(s, a, r, s', terminated)` from it directly and a truncated
//! episode still bootstraps from its true last state.

use crate::env::{Env, Outcome};
use crate::error::SimError;

pub struct VecEnv<E: Env> {
    envs: Vec<E>,
    obs_dim: usize,
    act_dim: usize,
    obs: Vec<f32>,
    next_obs: Vec<f32>,
    rewards: Vec<f32>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    outcomes: Vec<Outcome>,
    /// Return and length of the episode in progress, per env.
    ep_return: Vec<f64>,
    ep_len: Vec<u32>,
    /// Return and length of the episode that finished in the last step (valid
    /// where `done(i)`).
    last_return: Vec<f64>,
    last_len: Vec<u32>,
}

impl<E: Env> VecEnv<E> {
    /// Batches `envs` (at least one; all with the same space dimensions).
    pub fn new(envs: Vec<E>) -> Result<Self, SimError> {
        let first =
            envs.first().ok_or(SimError::Shape { what: "VecEnv envs".into(), expected: 1, got: 0 })?;
        let (obs_dim, act_dim) = (first.observation_space().dim(), first.action_space().dim());
        for e in &envs {
            if e.observation_space().dim() != obs_dim {
                return Err(SimError::Shape {
                    what: "observation dimension".into(),
                    expected: obs_dim,
                    got: e.observation_space().dim(),
                });
            }
            if e.action_space().dim() != act_dim {
                return Err(SimError::Shape {
                    what: "action dimension".into(),
                    expected: act_dim,
                    got: e.action_space().dim(),
                });
            }
        }
        let k = envs.len();
        Ok(Self {
            envs,
            obs_dim,
            act_dim,
            obs: vec![0.0; k * obs_dim],
            next_obs: vec![0.0; k * obs_dim],
            rewards: vec![0.0; k],
            terminated: vec![false; k],
            truncated: vec![false; k],
            outcomes: vec![Outcome::Running; k],
            ep_return: vec![0.0; k],
            ep_len: vec![0; k],
            last_return: vec![0.0; k],
            last_len: vec![0; k],
        })
    }

    pub fn num_envs(&self) -> usize {
        self.envs.len()
    }
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }
    pub fn act_dim(&self) -> usize {
        self.act_dim
    }

    /// Resets every env; with `Some(seed)` env `i` is seeded with `seed + i`.
    pub fn reset(&mut self, seed: Option<u64>) {
        self.reset_with(|i| seed.map(|s| s.wrapping_add(i as u64)));
    }

    /// Resets every env, env `i` with `seeds[i]` (`None`: its stream continues),
    /// Gymnasium's per-env seed list. `seeds` holds one entry per env.
    pub fn reset_each(&mut self, seeds: &[Option<u64>]) -> Result<(), SimError> {
        if seeds.len() != self.envs.len() {
            return Err(SimError::Shape {
                what: "seeds".into(),
                expected: self.envs.len(),
                got: seeds.len(),
            });
        }
        self.reset_with(|i| seeds[i]);
        Ok(())
    }

    fn reset_with(&mut self, seed_of: impl Fn(usize) -> Option<u64>) {
        for (i, (e, o)) in self.envs.iter_mut().zip(self.obs.chunks_exact_mut(self.obs_dim)).enumerate() {
            e.reset(seed_of(i), o);
        }
        self.next_obs.copy_from_slice(&self.obs);
        self.rewards.fill(0.0);
        self.terminated.fill(false);
        self.truncated.fill(false);
        self.outcomes.fill(Outcome::Running);
        self.ep_return.fill(0.0);
        self.ep_len.fill(0);
    }

    /// Steps every env with its row of `actions` (`K × act_dim`), auto-resetting
    /// the envs whose episode ended.
    pub fn step(&mut self, actions: &[f32]) -> Result<(), SimError> {
        self.step_range(0..self.envs.len(), actions)
    }

    /// Steps only the envs in `envs` (a group of an actor that pipelines its inference
    /// requests) with their rows of `actions` (`envs.len() × act_dim`); the rows of the
    /// other envs (observations, rewards, flags) keep what their last step left.
    pub fn step_range(&mut self, envs: std::ops::Range<usize>, actions: &[f32]) -> Result<(), SimError> {
        let k = self.envs.len();
        if envs.start > envs.end || envs.end > k {
            return Err(SimError::Shape { what: format!("env range {envs:?}"), expected: k, got: envs.end });
        }
        if actions.len() != envs.len() * self.act_dim {
            return Err(SimError::Shape {
                what: "actions".into(),
                expected: envs.len() * self.act_dim,
                got: actions.len(),
            });
        }
        let (od, ad) = (self.obs_dim, self.act_dim);
        for (j, i) in envs.clone().enumerate() {
            let o = &mut self.obs[i * od..(i + 1) * od];
            let st = self.envs[i].step(&actions[j * ad..(j + 1) * ad], o);
            self.next_obs[i * od..(i + 1) * od].copy_from_slice(o);
            self.rewards[i] = st.reward;
            self.terminated[i] = st.terminated;
            self.truncated[i] = st.truncated;
            self.outcomes[i] = st.outcome;
            self.ep_return[i] += st.reward as f64;
            self.ep_len[i] += 1;
            if st.done() {
                self.last_return[i] = self.ep_return[i];
                self.last_len[i] = self.ep_len[i];
                self.ep_return[i] = 0.0;
                self.ep_len[i] = 0;
                self.envs[i].reset(None, o);
            }
        }
        Ok(())
    }

    /// Current observations (`K × obs_dim`): after an auto-reset, the new episode's.
    pub fn obs(&self) -> &[f32] {
        &self.obs
    }
    /// The `s'` of the last step for every env (`K × obs_dim`).
    pub fn next_obs(&self) -> &[f32] {
        &self.next_obs
    }
    /// The final observation of env `i`'s episode if it ended in the last step.
    pub fn final_obs(&self, i: usize) -> Option<&[f32]> {
        self.done(i).then(|| &self.next_obs[i * self.obs_dim..(i + 1) * self.obs_dim])
    }
    pub fn rewards(&self) -> &[f32] {
        &self.rewards
    }
    pub fn terminated(&self) -> &[bool] {
        &self.terminated
    }
    pub fn truncated(&self) -> &[bool] {
        &self.truncated
    }
    pub fn outcomes(&self) -> &[Outcome] {
        &self.outcomes
    }
    pub fn done(&self, i: usize) -> bool {
        self.terminated[i] || self.truncated[i]
    }
    /// `(return, length)` of env `i`'s episode if it ended in the last step.
    pub fn finished_episode(&self, i: usize) -> Option<(f64, u32)> {
        self.done(i).then(|| (self.last_return[i], self.last_len[i]))
    }
    pub fn envs(&self) -> &[E] {
        &self.envs
    }
    pub fn env_mut(&mut self, i: usize) -> &mut E {
        &mut self.envs[i]
    }
}
