//! The single-process trainer: one environment, one agent, replay and the rate
//! limiter in one loop, with periodic deterministic evaluation on a separately
//! seeded environment. The experiments, the tests and `orchestrator train` reuse it;
//! it reports through an [`Observer`] (the orchestrator writes the CSV files), so
//! this module does no I/O.
//!
//! The loop, per environment step: act (uniformly random for the first
//! `random_steps`, then the policy with exploration), step, store the transition
//! (a timeout is stored as not terminated, so it bootstraps; with `n_step > 1` the
//! n-step transition that became complete, `crate::nstep`), then run updates while
//! the rate limiter allows — `samples_per_insert` updates per step on average once
//! `min_size` transitions are in. At episode end the agent is told (OU reset, ε decay).
//! With `epsilon` set, a policy step is replaced by a uniform random action with
//! probability ε (`crate::epsilon`), ε decaying per episode, warm-up steps included.

use crate::agent::{Agent, UpdateStats, scale_action};
use crate::epsilon::{ContinuousEpsilon, EpsilonConfig};
use crate::noise_anneal::NoiseAnneal;
use crate::nstep::NStep;
use crate::priority::PriorityConfig;
use crate::rate_limiter::{RateLimiter, RateLimiterConfig, RateLimiterError};
use crate::reduction::StateReducer;
use crate::replay::{Batch, Replay, ReplayError};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use roam_sim::{Env, Outcome};
use std::collections::VecDeque;
use std::time::Instant;

/// What the loop does (the `[run]` and `[replay]` sections of the config).
#[derive(Debug, Clone)]
pub struct TrainerConfig {
    /// Environment steps to run (the most; see `episodes`).
    pub steps: u64,
    /// Stop after this many finished training episodes (0: no episode limit), the
    /// paper's episode budgets (Tables 1–2: 300 / 500 episodes).
    pub episodes: u64,
    /// Uniformly random actions for this many first steps (exploration warm-up).
    pub random_steps: u64,
    /// Evaluate every this many environment steps (0: only at the end).
    pub eval_every: u64,
    /// Deterministic episodes per evaluation.
    pub eval_episodes: usize,
    /// Seed of the training env, the warm-up actions and the replay sampling; the
    /// evaluation env uses seeds `eval_seed + i` for episode `i`, every evaluation.
    pub seed: u64,
    pub eval_seed: u64,
    /// Replay capacity in transitions.
    pub replay_capacity: usize,
    /// The samples-per-insert rate limiter.
    pub rate: RateLimiterConfig,
    /// One learner record per this many updates.
    pub learner_log_every: u64,
    /// The paper's ε-greedy on top of the agent's own exploration (TD3 / DDPG,
    /// `algo.exploration = "epsilon"`); `None`: the agent's noise only.
    pub epsilon: Option<EpsilonConfig>,
    /// The per-episode scale of the agent's exploration noise (`crate::noise_anneal`).
    pub noise_anneal: NoiseAnneal,
    /// Env steps per stored transition (`replay.n_step`; 1: one-step transitions).
    pub n_step: usize,
    /// `[replay.priority]`: prioritized sampling when `alpha > 0`.
    pub priority: PriorityConfig,
    /// The discount of the n-step returns: the agent's `γ`.
    pub gamma: f32,
}

impl Default for TrainerConfig {
    fn default() -> Self {
        Self {
            steps: 20_000,
            episodes: 0,
            random_steps: 1_000,
            eval_every: 2_000,
            eval_episodes: 10,
            seed: 0,
            eval_seed: 1_000_000,
            replay_capacity: 1_000_000,
            rate: RateLimiterConfig::default(),
            learner_log_every: 250,
            epsilon: None,
            noise_anneal: NoiseAnneal::default(),
            n_step: 1,
            priority: PriorityConfig::default(),
            gamma: 0.99,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error("replay: {0}")]
    Replay(#[from] ReplayError),
    #[error("rate limiter: {0}")]
    RateLimiter(#[from] RateLimiterError),
    #[error("the agent expects observations of {agent} entries, the (reduced) environment gives {env}")]
    ObsDim { agent: usize, env: usize },
    #[error("the agent has {agent} action dimensions, the environment {env}")]
    ActDim { agent: usize, env: usize },
}

/// One finished training episode.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeRecord {
    pub env_step: u64,
    /// Updates done when the episode ended (the single-process policy version).
    pub updates: u64,
    pub episode: u64,
    pub ret: f64,
    pub length: u32,
    pub outcome: Outcome,
    /// Successes among the last 50 episodes (the paper's sliding window).
    pub success_rate_50: f64,
}

/// Learner statistics averaged over `learner_log_every` updates.
#[derive(Debug, Clone, PartialEq)]
pub struct LearnerRecord {
    pub env_step: u64,
    pub updates: u64,
    pub critic_loss: f64,
    /// NaN when no actor update happened in the window (DDQN).
    pub actor_loss: f64,
    pub q_mean: f64,
    /// Updates per second of update time in the window.
    pub updates_per_sec: f64,
    pub replay_size: usize,
}

/// One deterministic evaluation.
#[derive(Debug, Clone, PartialEq)]
pub struct EvalRecord {
    pub env_step: u64,
    pub updates: u64,
    pub mean_return: f64,
    pub std_return: f64,
    pub mean_length: f64,
    /// Fraction of evaluation episodes that ended in `Outcome::Success`.
    pub success_rate: f64,
}

/// Receives the trainer's records (all methods optional).
pub trait Observer {
    fn on_episode(&mut self, _r: &EpisodeRecord) {}
    fn on_learner(&mut self, _r: &LearnerRecord) {}
    fn on_eval(&mut self, _r: &EvalRecord) {}
    /// Called every 1000 environment steps.
    fn on_progress(&mut self, _env_step: u64, _updates: u64) {}
}

/// An observer that keeps nothing.
pub struct NoObserver;
impl Observer for NoObserver {}

#[derive(Debug, Clone)]
pub struct TrainSummary {
    pub env_steps: u64,
    pub updates: u64,
    pub episodes: u64,
    pub final_eval: EvalRecord,
    /// Every evaluation, in order (the final one last).
    pub evals: Vec<EvalRecord>,
    pub success_rate_50: f64,
    pub wall_seconds: f64,
}

/// Applies the optional reducer: `raw` → `out`.
fn reduce(reducer: Option<&dyn StateReducer>, raw: &[f32], out: &mut [f32]) {
    match reducer {
        Some(r) => r.reduce(raw, out),
        None => out.copy_from_slice(raw),
    }
}

/// Runs `episodes` deterministic episodes (no exploration) with seeds
/// `seed, seed + 1, …`.
pub fn evaluate<E: Env>(
    env: &mut E,
    agent: &mut dyn Agent,
    reducer: Option<&dyn StateReducer>,
    episodes: usize,
    seed: u64,
) -> (f64, f64, f64, f64) {
    let raw_dim = env.observation_space().dim();
    let (low, high) = (env.action_space().low.clone(), env.action_space().high.clone());
    let mut raw = vec![0.0; raw_dim];
    let mut obs = vec![0.0; agent.obs_dim()];
    let mut a = vec![0.0; agent.act_dim()];
    let mut a_env = vec![0.0; agent.act_dim()];
    let (mut rets, mut lens, mut succ) = (Vec::with_capacity(episodes), 0.0, 0usize);
    for ep in 0..episodes {
        env.reset(Some(seed + ep as u64), &mut raw);
        let mut ret = 0.0f64;
        loop {
            reduce(reducer, &raw, &mut obs);
            agent.act(&obs, false, &mut a);
            scale_action(&a, &low, &high, &mut a_env);
            let s = env.step(&a_env, &mut raw);
            ret += s.reward as f64;
            lens += 1.0;
            if s.done() {
                succ += (s.outcome == Outcome::Success) as usize;
                break;
            }
        }
        rets.push(ret);
    }
    let n = episodes.max(1) as f64;
    let mean = rets.iter().sum::<f64>() / n;
    let std = (rets.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / n).sqrt();
    (mean, std, lens / n, succ as f64 / n)
}

/// Trains `agent` on `env` for `cfg.steps` steps; `eval_env` is only used for
/// evaluation.
pub fn train<E: Env>(
    env: &mut E,
    eval_env: &mut E,
    agent: &mut dyn Agent,
    reducer: Option<&dyn StateReducer>,
    cfg: &TrainerConfig,
    observer: &mut dyn Observer,
) -> Result<TrainSummary, TrainError> {
    let start = Instant::now();
    let raw_dim = env.observation_space().dim();
    let obs_dim = reducer.map_or(raw_dim, |r| r.out_dim());
    if agent.obs_dim() != obs_dim {
        return Err(TrainError::ObsDim { agent: agent.obs_dim(), env: obs_dim });
    }
    let act_dim = env.action_space().dim();
    if agent.act_dim() != act_dim {
        return Err(TrainError::ActDim { agent: agent.act_dim(), env: act_dim });
    }
    let (low, high) = (env.action_space().low.clone(), env.action_space().high.clone());
    let mut replay = Replay::new(cfg.replay_capacity, obs_dim, act_dim, cfg.seed ^ 0x007e_91a1)?
        .with_priorities(cfg.priority);
    let mut limiter = RateLimiter::new(cfg.rate)?;
    let mut batch = Batch::new(agent.batch_size(), obs_dim, act_dim);
    let mut nstep = NStep::new(cfg.n_step.max(1), cfg.gamma, 1, obs_dim, act_dim);
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ 0xac7_0001);
    let mut eps =
        cfg.epsilon.map(|c| (ContinuousEpsilon::new(c, 1), ChaCha8Rng::seed_from_u64(cfg.seed ^ 0xe95_0001)));

    let mut raw = vec![0.0; raw_dim];
    let mut obs = vec![0.0; obs_dim];
    let mut next_obs = vec![0.0; obs_dim];
    let mut a = vec![0.0; act_dim];
    let mut a_env = vec![0.0; act_dim];
    env.reset(Some(cfg.seed), &mut raw);
    reduce(reducer, &raw, &mut obs);

    let (mut episodes, mut ep_ret, mut ep_len) = (0u64, 0.0f64, 0u32);
    let mut window: VecDeque<bool> = VecDeque::with_capacity(50);
    let mut evals = Vec::new();
    let mut acc = (0.0f64, 0.0f64, 0u64, 0.0f64, 0u64, 0.0f64); // critic, actor, actor n, q, n, seconds

    let mut run_eval =
        |agent: &mut dyn Agent, step: u64, observer: &mut dyn Observer, evals: &mut Vec<EvalRecord>| {
            let (mean, std, len, succ) = evaluate(eval_env, agent, reducer, cfg.eval_episodes, cfg.eval_seed);
            let r = EvalRecord {
                env_step: step,
                updates: agent.updates(),
                mean_return: mean,
                std_return: std,
                mean_length: len,
                success_rate: succ,
            };
            observer.on_eval(&r);
            evals.push(r);
        };

    let mut last_step = 0;
    for step in 1..=cfg.steps {
        last_step = step;
        if step <= cfg.random_steps {
            a.iter_mut().for_each(|v| *v = rng.random_range(-1.0..=1.0));
        } else {
            agent.act(&obs, true, &mut a);
            if let Some((e, erng)) = &mut eps {
                e.apply(0, erng, &mut a);
            }
        }
        scale_action(&a, &low, &high, &mut a_env);
        let s = env.step(&a_env, &mut raw);
        reduce(reducer, &raw, &mut next_obs);
        let mut pushed = Ok(());
        nstep.push(0, &obs, &a, s.reward, &next_obs, s.terminated, s.truncated, |t, _| {
            if pushed.is_ok() {
                pushed = replay.push(t);
                limiter.on_insert(1);
            }
        });
        pushed?;
        ep_ret += s.reward as f64;
        ep_len += 1;
        std::mem::swap(&mut obs, &mut next_obs);

        while limiter.can_sample() {
            replay.sample(&mut batch)?;
            let t0 = Instant::now();
            let UpdateStats { critic_loss, actor_loss, q_mean } = agent.update(&batch);
            replay.update_priorities(&batch, agent.td_errors());
            acc.5 += t0.elapsed().as_secs_f64();
            limiter.on_sample();
            acc.0 += critic_loss as f64;
            if let Some(l) = actor_loss {
                acc.1 += l as f64;
                acc.2 += 1;
            }
            acc.3 += q_mean as f64;
            acc.4 += 1;
            if acc.4 == cfg.learner_log_every {
                let n = acc.4 as f64;
                observer.on_learner(&LearnerRecord {
                    env_step: step,
                    updates: agent.updates(),
                    critic_loss: acc.0 / n,
                    actor_loss: if acc.2 > 0 { acc.1 / acc.2 as f64 } else { f64::NAN },
                    q_mean: acc.3 / n,
                    updates_per_sec: n / acc.5.max(1e-12),
                    replay_size: replay.len(),
                });
                acc = (0.0, 0.0, 0, 0.0, 0, 0.0);
            }
        }

        if s.done() {
            episodes += 1;
            if window.len() == 50 {
                window.pop_front();
            }
            window.push_back(s.outcome == Outcome::Success);
            observer.on_episode(&EpisodeRecord {
                env_step: step,
                updates: agent.updates(),
                episode: episodes,
                ret: ep_ret,
                length: ep_len,
                outcome: s.outcome,
                success_rate_50: window.iter().filter(|w| **w).count() as f64 / window.len() as f64,
            });
            agent.end_episode();
            agent.set_noise_scale(cfg.noise_anneal.scale_at(episodes));
            if let Some((e, _)) = &mut eps {
                e.end_episode(0);
            }
            ep_ret = 0.0;
            ep_len = 0;
            env.reset(None, &mut raw);
            reduce(reducer, &raw, &mut obs);
            if cfg.episodes > 0 && episodes >= cfg.episodes {
                break;
            }
        }
        if step % 1000 == 0 {
            observer.on_progress(step, agent.updates());
        }
        if cfg.eval_every > 0 && step % cfg.eval_every == 0 && step != cfg.steps {
            run_eval(agent, step, observer, &mut evals);
        }
    }
    run_eval(agent, last_step, observer, &mut evals);
    let success_rate_50 = if window.is_empty() {
        0.0
    } else {
        window.iter().filter(|w| **w).count() as f64 / window.len() as f64
    };
    Ok(TrainSummary {
        env_steps: last_step,
        updates: agent.updates(),
        episodes,
        final_eval: evals.last().cloned().unwrap(),
        evals,
        success_rate_50,
        wall_seconds: start.elapsed().as_secs_f64(),
    })
}
