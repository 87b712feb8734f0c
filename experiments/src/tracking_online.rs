//! The TD3 tracking controller that keeps learning during the evaluation run, as
//! the paper's does (its §6 shows the wheel-speed vibration that comes with it):
//! a copy of the trained agent, a replay of its own, and one TD3 update per
//! control period once that replay holds a minibatch.
//!
//! Each `control` call builds the eq. 36 observation ([`write_observation`]),
//! completes the previous step's transition `(s, a, r, s')` with it (the reward
//! came through [`TrackingController::feedback`]), stores it, updates, then acts.
//! The evaluation run starts with an empty replay (the trained agent's replay
//! stays with the trainer), so updates start after `batch_size` steps (25.6 s at
//! 0.1 s with the default 256) — before the tracking experiment's 30 s
//! convergence time. Actions are the deterministic policy's, or with
//! `explore` the training's exploration noise added (TD3 learning online as it
//! trained). Everything is seeded: the agent's own state and the replay's
//! sampling seed, so a run repeats exactly.

use anyhow::{Context, Result};
use roam_rl::agent::Agent;
use roam_rl::checkpoint::{Checkpoint, to_safetensors};
use roam_rl::replay::{Batch, Replay, Transition};
use roam_sim::tracking::tracking_env::{OBS_DIM, write_observation};
use roam_sim::tracking::{Reference, RobotState, TrackingConfig, TrackingController};

/// Replay capacity of the online learner: every step of a 10⁵-period run.
const ONLINE_REPLAY: usize = 100_000;

/// A copy of `agent` (networks, targets, optimiser moments, counters), made by
/// round-tripping its checkpoint tensors in memory into `fresh`, an agent of the
/// same algorithm and shapes.
pub fn copy_agent(agent: &dyn Agent, mut fresh: Box<dyn Agent>) -> Result<Box<dyn Agent>> {
    let (tensors, mut meta) = agent.state();
    meta.insert("algo".to_string(), agent.name().to_string());
    let bytes = to_safetensors(&tensors, &meta).map_err(|e| anyhow::anyhow!("copying the agent: {e}"))?;
    let ck = Checkpoint::from_bytes(&bytes, std::path::Path::new("<in memory>"))?;
    fresh.load_state(&ck).context("copying the agent")?;
    Ok(fresh)
}

/// TD3 (or any [`Agent`]) learning online while it tracks.
pub struct OnlinePolicyController {
    agent: Box<dyn Agent>,
    cfg: TrackingConfig,
    explore: bool,
    replay: Replay,
    batch: Batch,
    prev_action: [f64; 2],
    obs: [f32; OBS_DIM],
    action: [f32; 2],
    /// The last step's `(s, a, r, terminated)`, waiting for its `s'`.
    pending: Option<([f32; OBS_DIM], [f32; 2], f32, bool)>,
    last: Option<([f32; OBS_DIM], [f32; 2])>,
    updates: u64,
}

impl OnlinePolicyController {
    /// `agent` is the trained one (moved in: it keeps changing); `seed` seeds the replay.
    pub fn new(agent: Box<dyn Agent>, cfg: &TrackingConfig, explore: bool, seed: u64) -> Result<Self> {
        let replay = Replay::new(ONLINE_REPLAY, OBS_DIM, 2, seed ^ 0x0711_ae01)?;
        let batch = Batch::new(agent.batch_size(), OBS_DIM, 2);
        Ok(Self {
            agent,
            cfg: cfg.clone(),
            explore,
            replay,
            batch,
            prev_action: [0.0; 2],
            obs: [0.0; OBS_DIM],
            action: [0.0; 2],
            pending: None,
            last: None,
            updates: 0,
        })
    }

    /// Updates done during this controller's runs.
    pub fn updates(&self) -> u64 {
        self.updates
    }

    pub fn agent(&self) -> &dyn Agent {
        self.agent.as_ref()
    }

    /// Stores the finished transition ending in `self.obs` and updates once when
    /// the replay holds a minibatch.
    fn learn(&mut self) {
        let Some((obs, action, reward, terminated)) = self.pending.take() else { return };
        let t = Transition { obs: &obs, action: &action, reward, next_obs: &self.obs, terminated, steps: 1 };
        // The env's observations, actions and rewards are finite; a refused
        // transition (non-finite) is dropped rather than poisoning the networks.
        if self.replay.push(t).is_err() || self.replay.len() < self.batch.size {
            return;
        }
        if self.replay.sample(&mut self.batch).is_ok() {
            self.agent.update(&self.batch);
            self.updates += 1;
        }
    }
}

impl TrackingController for OnlinePolicyController {
    fn reset(&mut self) {
        self.prev_action = [0.0; 2];
        self.pending = None;
        self.last = None;
    }

    fn control(&mut self, state: &RobotState, reference: &Reference, _dt: f64) -> [f32; 2] {
        write_observation(&self.cfg, state, reference, self.prev_action, &mut self.obs);
        self.learn();
        self.agent.act(&self.obs, self.explore, &mut self.action);
        // As the environment: clamp to [-1, 1] and remember the clamped action (NaN → 0).
        let clamped: [f32; 2] = std::array::from_fn(|i| {
            let x = self.action[i];
            if x.is_nan() { 0.0 } else { x.clamp(-1.0, 1.0) }
        });
        self.prev_action = clamped.map(f64::from);
        // Replay stores the action the env applied, as the trainer's does.
        self.last = Some((self.obs, clamped));
        self.action
    }

    fn feedback(&mut self, reward: f32, terminated: bool) {
        if let Some((obs, action)) = self.last.take() {
            self.pending = Some((obs, action, reward, terminated));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use roam_rl::td3::{Td3, Td3Config};
    use roam_sim::tracking::{EvalOptions, evaluate};

    fn agent(seed: u64) -> Box<dyn Agent> {
        let cfg = Td3Config { batch_size: 32, hidden: vec![16, 16], ..Default::default() };
        Box::new(Td3::new(OBS_DIM, 2, cfg, seed))
    }

    fn run(seed: u64) -> (Vec<f32>, u64, Vec<f64>) {
        let cfg = TrackingConfig::default();
        let mut c = OnlinePolicyController::new(agent(3), &cfg, true, seed).unwrap();
        let opts = EvalOptions { duration: 10.0, convergence_time: 0.0, seed };
        let ev = evaluate(&cfg, &mut c, &opts).unwrap();
        let xs = ev.samples.iter().map(|s| s.x).collect();
        (c.agent().policy().params().to_vec(), c.updates(), xs)
    }

    /// 100 steps with a 32-row minibatch: updates from the 33rd step's transition
    /// on, one per step (the 100th step's transition waits for a next call that
    /// never comes): 99 − 32 + 1 = 68 updates, and the actor's weights move.
    #[test]
    fn online_controller_updates_and_repeats_for_a_seed() {
        let before = agent(3).policy().params().to_vec();
        let (after, updates, xs) = run(5);
        assert_eq!(updates, 68);
        let moved = before.iter().zip(&after).filter(|(a, b)| a != b).count();
        assert!(moved > before.len() / 2, "only {moved} of {} actor weights changed", before.len());
        // Same seed: the same weights and trajectory, bit for bit.
        let (again, _, xs2) = run(5);
        assert_eq!(after, again);
        assert_eq!(xs, xs2);
    }

    #[test]
    fn copy_agent_copies_the_policy() {
        let a = agent(1);
        let b = copy_agent(a.as_ref(), agent(2)).unwrap();
        assert_eq!(a.policy().params(), b.policy().params());
        assert_ne!(agent(2).policy().params(), b.policy().params());
    }
}
