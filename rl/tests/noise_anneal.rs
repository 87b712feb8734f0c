//! `[algo.noise_anneal]` reaches the agents: the trainer scales the noise after
//! every episode by the schedule, and TD3's and DDPG's exploration follow the scale.

use roam_rl::agent::{Agent, UpdateStats};
use roam_rl::checkpoint::{Checkpoint, CheckpointError, TensorRef};
use roam_rl::ddpg::{Ddpg, DdpgConfig};
use roam_rl::nn::Mlp;
use roam_rl::noise_anneal::NoiseAnneal;
use roam_rl::rate_limiter::RateLimiterConfig;
use roam_rl::replay::Batch;
use roam_rl::td3::{Td3, Td3Config};
use roam_rl::trainer::{NoObserver, TrainerConfig, train};
use roam_sim::Pendulum;
use std::collections::BTreeMap;

/// TD3 that records every noise scale the trainer sets.
struct Recording {
    inner: Td3,
    scales: Vec<f32>,
}

impl Agent for Recording {
    fn name(&self) -> &'static str {
        self.inner.name()
    }
    fn obs_dim(&self) -> usize {
        self.inner.obs_dim()
    }
    fn act_dim(&self) -> usize {
        self.inner.act_dim()
    }
    fn batch_size(&self) -> usize {
        self.inner.batch_size()
    }
    fn act(&mut self, obs: &[f32], explore: bool, action: &mut [f32]) {
        self.inner.act(obs, explore, action)
    }
    fn update(&mut self, batch: &Batch) -> UpdateStats {
        self.inner.update(batch)
    }
    fn set_noise_scale(&mut self, scale: f32) {
        self.scales.push(scale);
        self.inner.set_noise_scale(scale)
    }
    fn updates(&self) -> u64 {
        self.inner.updates()
    }
    fn td_errors(&self) -> &[f32] {
        self.inner.td_errors()
    }
    fn policy(&self) -> &Mlp {
        self.inner.policy()
    }
    fn state(&self) -> (Vec<TensorRef<'_>>, BTreeMap<String, String>) {
        self.inner.state()
    }
    fn load_state(&mut self, ck: &Checkpoint) -> Result<(), CheckpointError> {
        self.inner.load_state(ck)
    }
}

#[test]
fn the_trainer_sets_the_scheduled_scale_after_every_episode() {
    let anneal = NoiseAnneal { from_episode: 2, to_episode: 6, final_scale: 0.2 };
    let cfg = TrainerConfig {
        steps: 2000, // Pendulum: ten episodes of 200 steps
        eval_every: 0,
        eval_episodes: 1,
        replay_capacity: 10_000,
        rate: RateLimiterConfig { min_size: 500, samples_per_insert: 0.1, error_buffer: 100.0 },
        noise_anneal: anneal,
        ..Default::default()
    };
    let td3 = Td3::new(3, 1, Td3Config { hidden: vec![16, 16], batch_size: 32, ..Default::default() }, 0);
    let mut agent = Recording { inner: td3, scales: Vec::new() };
    let s =
        train(&mut Pendulum::default(), &mut Pendulum::default(), &mut agent, None, &cfg, &mut NoObserver)
            .unwrap();
    assert_eq!(s.episodes, 10);
    let want: Vec<f32> = (1..=10).map(|n| anneal.scale_at(n)).collect();
    assert_eq!(agent.scales, want);
    assert_eq!(&want[..3], &[1.0, 1.0, 0.8]);
}

/// The first `steps` explored actions' deviations from the deterministic one.
fn deviations(agent: &mut dyn Agent, steps: usize) -> Vec<f32> {
    let obs = [0.3f32, -0.2, 0.1];
    let (mut greedy, mut a) = ([0.0f32], [0.0f32]);
    agent.act(&obs, false, &mut greedy);
    assert!(greedy[0].abs() < 0.5, "the noise stays clear of the clip: {greedy:?}");
    (0..steps)
        .map(|_| {
            agent.act(&obs, true, &mut a);
            a[0] - greedy[0]
        })
        .collect()
}

/// Two agents of one seed draw the same noise: the scaled one's is the other's × scale.
fn scaled_exactly(full: &[f32], scaled: &[f32], scale: f32) {
    assert!(full.iter().any(|d| d.abs() > 1e-2), "{full:?}");
    for (f, s) in full.iter().zip(scaled) {
        assert!((s - scale * f).abs() < 1e-5, "{s} against {scale} × {f}");
    }
}

#[test]
fn td3_and_ddpg_noise_follows_the_scale() {
    let td3 = || Td3::new(3, 1, Td3Config { hidden: vec![8], ..Default::default() }, 1);
    let full = deviations(&mut td3(), 200);
    let mut half = td3();
    half.set_noise_scale(0.5);
    scaled_exactly(&full, &deviations(&mut half, 200), 0.5);
    let ddpg = || Ddpg::new(3, 1, DdpgConfig { hidden: vec![8], ..Default::default() }, 1);
    let full = deviations(&mut ddpg(), 100);
    let mut quarter = ddpg();
    quarter.set_noise_scale(0.25);
    scaled_exactly(&full, &deviations(&mut quarter, 100), 0.25);
}
