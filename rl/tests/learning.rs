//! Short, honest learning tests: each algorithm must actually learn in a budget
//! that runs in seconds in release. Thresholds have wide margins over the outcomes
//! measured across seeds (see docs/results.md for the long runs and the figures).
//!
//! Each test runs seed 0; `ROAM_TEST_SEEDS=0,1,2,3,4 cargo test --release -p roam-rl
//! --test learning -- --nocapture` runs (and prints) every listed seed, which is how
//! the margins below were checked.

use roam_rl::agent::Agent;
use roam_rl::ddpg::{Ddpg, DdpgConfig};
use roam_rl::ddqn::{Ddqn, DdqnConfig};
use roam_rl::rate_limiter::RateLimiterConfig;
use roam_rl::td3::{Td3, Td3Config};
use roam_rl::trainer::{NoObserver, TrainerConfig, train};
use roam_sim::{BoxSpace, Env, Outcome, Pendulum, Step};

fn seeds() -> Vec<u64> {
    std::env::var("ROAM_TEST_SEEDS")
        .ok()
        .map(|v| {
            v.split(',')
                .map(|s| s.trim().parse().expect("ROAM_TEST_SEEDS: comma-separated integers"))
                .collect()
        })
        .unwrap_or_else(|| vec![0])
}

fn pendulum_trainer(steps: u64, seed: u64) -> TrainerConfig {
    TrainerConfig {
        steps,
        seed,
        eval_every: 0,
        eval_episodes: 20,
        eval_seed: 77_000,
        replay_capacity: 100_000,
        rate: RateLimiterConfig { min_size: 1000, samples_per_insert: 1.0, error_buffer: 100.0 },
        ..Default::default()
    }
}

fn run_pendulum(agent: &mut dyn Agent, steps: u64, seed: u64) -> f64 {
    let s = train(
        &mut Pendulum::default(),
        &mut Pendulum::default(),
        agent,
        None,
        &pendulum_trainer(steps, seed),
        &mut NoObserver,
    )
    .unwrap();
    s.final_eval.mean_return
}

/// Trains a fresh agent per seed for 10,000 Pendulum steps; each one's eval return
/// must reach `floor`.
fn learns_pendulum(name: &str, floor: f64, make: impl Fn(u64) -> Box<dyn Agent>) {
    for seed in seeds() {
        let ret = run_pendulum(make(seed).as_mut(), 10_000, seed);
        eprintln!("{} pendulum seed {seed}: eval return {ret:.1}", name.to_lowercase());
        assert!(ret >= floor, "{name} seed {seed}: eval return {ret}");
    }
}

/// TD3 swings Pendulum up within 10,000 steps: random play scores about −1200;
/// across seeds 0–4 this configuration reached −171 … −262 (20 eval episodes).
#[test]
fn td3_learns_pendulum() {
    let cfg = Td3Config {
        hidden: vec![64, 64],
        actor_lr: 1e-3,
        critic_lr: 1e-3,
        gamma: 0.98,
        ..Default::default()
    };
    learns_pendulum("TD3", -400.0, |seed| Box::new(Td3::new(3, 1, cfg.clone(), seed)));
}

/// DDPG with OU noise learns Pendulum too: seeds 0–4 reached −176 … −187.
#[test]
fn ddpg_learns_pendulum() {
    let cfg = DdpgConfig {
        hidden: vec![64, 64],
        actor_lr: 1e-3,
        critic_lr: 1e-3,
        gamma: 0.98,
        ..Default::default()
    };
    learns_pendulum("DDPG", -300.0, |seed| Box::new(Ddpg::new(3, 1, cfg.clone(), seed)));
}

/// A one-dimensional corridor: the agent starts near the middle and must reach
/// `x ≥ 1` (success, terminal, +1); `x ≤ −1` is a collision (terminal, −1); every
/// step costs 0.05; 60 steps time out. Moving right every step is optimal.
struct Corridor {
    x: f32,
    t: u32,
    rng: u64,
    obs_space: BoxSpace,
    act_space: BoxSpace,
}

impl Corridor {
    fn new() -> Self {
        Self {
            x: 0.0,
            t: 0,
            rng: 1,
            obs_space: BoxSpace::uniform(1, -1.0, 1.0),
            act_space: BoxSpace::uniform(1, -1.0, 1.0),
        }
    }
}

impl Env for Corridor {
    fn observation_space(&self) -> &BoxSpace {
        &self.obs_space
    }
    fn action_space(&self) -> &BoxSpace {
        &self.act_space
    }
    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) {
        if let Some(s) = seed {
            self.rng = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407) | 1;
        }
        self.rng ^= self.rng << 13;
        self.rng ^= self.rng >> 7;
        self.rng ^= self.rng << 17;
        self.x = ((self.rng >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 0.6;
        self.t = 0;
        obs[0] = self.x;
    }
    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Step {
        self.x += 0.1 * action[0].clamp(-1.0, 1.0);
        self.t += 1;
        obs[0] = self.x;
        let (reward, terminated, outcome) = if self.x >= 1.0 {
            (1.0, true, Outcome::Success)
        } else if self.x <= -1.0 {
            (-1.0, true, Outcome::Collision)
        } else {
            (-0.05, false, Outcome::Running)
        };
        let truncated = !terminated && self.t >= 60;
        Step { reward, terminated, truncated, outcome: if truncated { Outcome::Timeout } else { outcome } }
    }
}

/// Double DQN with the paper's ε schedule learns the corridor: every evaluation
/// episode succeeds (seeds 0–9 all reached 100 % success in this budget).
#[test]
fn ddqn_learns_the_corridor() {
    let cfg = DdqnConfig {
        hidden: vec![32, 32],
        bins: 3,
        batch_size: 32,
        gamma: 0.95,
        target_update_every: 200,
        ..Default::default()
    };
    for seed in seeds() {
        let mut agent = Ddqn::new(1, 1, cfg.clone(), seed);
        let tc = TrainerConfig {
            steps: 8_000,
            random_steps: 500,
            eval_every: 0,
            eval_episodes: 20,
            seed,
            eval_seed: 5_000,
            replay_capacity: 10_000,
            rate: RateLimiterConfig { min_size: 500, samples_per_insert: 1.0, error_buffer: 10.0 },
            ..Default::default()
        };
        let s = train(&mut Corridor::new(), &mut Corridor::new(), &mut agent, None, &tc, &mut NoObserver)
            .unwrap();
        eprintln!(
            "ddqn corridor seed {seed}: success {:.2}, epsilon {:.3}",
            s.final_eval.success_rate,
            agent.epsilon()
        );
        assert!(s.final_eval.success_rate >= 0.9, "DDQN seed {seed}: success {}", s.final_eval.success_rate);
        assert!(agent.epsilon() < 0.5, "epsilon decayed per episode: {}", agent.epsilon());
    }
}
