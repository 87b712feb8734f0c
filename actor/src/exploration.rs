//! How an actor explores around the served action: Gaussian noise σ_i for the
//! continuous algorithms (TD3, DDPG), with `algo.exploration = "epsilon"` also the
//! paper's ε-greedy per env (a uniformly random action with probability ε, ε of each
//! env decaying after each of its episodes), and ε-greedy over the discrete action
//! grid for Double DQN.
//!
//! Double DQN (the paper's §5 schedule, `roam_rl::ddqn::EpsilonSchedule`): each row
//! (env) takes, with probability ε, a uniformly random discrete action, else the
//! server's greedy action; the warm-up (`run.random_steps`) draws uniformly random
//! discrete actions, so every action that leaves the actor is on the grid the learner
//! checks. ε is **per actor**: one ε for the actor's K envs, multiplied by
//! `epsilon_decay` (floor `epsilon_min`) after *every* episode any of them finishes
//! — the paper's "after every episode" with the actor as the agent. A one-env actor
//! therefore follows exactly the schedule of `orchestrator train`; an actor of K envs
//! reaches the floor after as many of its episodes, i.e. K times sooner in steps.
//! All actors run the same schedule (no Ape-X spread of ε: `actor.noise_sigma` and
//! `actor.noise_spread` apply to TD3/DDPG only); they differ by their seeded RNGs.
//! ε lives in the actor's process only; a restarted actor (or one of a resumed run)
//! is told how many episodes its id already finished (`ActorParams::start_episodes`;
//! `up` counts them in the run's `episodes.csv`) and continues the schedule from
//! there ([`EpsilonGreedy::continuing`]) instead of restarting at `epsilon_start`.
//!
//! [`Explorer`] is what the actor's loop holds: the warm-up, the noise or ε-greedy,
//! and the seeded RNG they draw from, in one fixed order per step.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use roam_rl::ddqn::{ActionGrid, EpsilonSchedule};
use roam_rl::epsilon::{ContinuousEpsilon, EpsilonConfig};
use roam_rl::noise_anneal::NoiseAnneal;

/// The actor's exploration, chosen from `algo.kind` by whoever builds the params.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Exploration {
    /// TD3 / DDPG: Gaussian noise σ_i (`actor.noise_sigma`, `actor.noise_spread`),
    /// scaled per env by `anneal` after each of its episodes.
    Gaussian { anneal: NoiseAnneal },
    /// TD3 / DDPG with `algo.exploration = "epsilon"`: per env, with probability ε a
    /// uniformly random action, else the served action plus the Gaussian noise σ_i;
    /// ε of each env decays after each of its episodes (`roam_rl::epsilon`).
    GaussianEpsilon { schedule: EpsilonConfig, anneal: NoiseAnneal },
    /// Double DQN: ε-greedy over `grid`, ε following `schedule`.
    EpsilonGreedy { grid: ActionGrid, schedule: EpsilonSchedule },
}

impl Default for Exploration {
    /// Constant Gaussian noise.
    fn default() -> Self {
        Exploration::Gaussian { anneal: NoiseAnneal::default() }
    }
}

/// ε-greedy state of one actor.
#[derive(Debug, Clone)]
pub struct EpsilonGreedy {
    grid: ActionGrid,
    schedule: EpsilonSchedule,
}

impl EpsilonGreedy {
    pub fn new(grid: ActionGrid, schedule: EpsilonSchedule) -> Self {
        EpsilonGreedy { grid, schedule }
    }

    /// As [`EpsilonGreedy::new`] after `episodes` episodes of the schedule.
    pub fn continuing(grid: ActionGrid, mut schedule: EpsilonSchedule, episodes: u64) -> Self {
        for _ in 0..episodes {
            let before = schedule.epsilon();
            schedule.end_episode();
            if schedule.epsilon() == before {
                break; // at the floor
            }
        }
        EpsilonGreedy { grid, schedule }
    }

    pub fn epsilon(&self) -> f32 {
        self.schedule.epsilon()
    }

    pub fn grid(&self) -> ActionGrid {
        self.grid
    }

    /// One of the actor's episodes ended.
    pub fn end_episode(&mut self) {
        self.schedule.end_episode();
    }

    /// Uniformly random discrete actions for every row of `act` (the warm-up).
    pub fn random(&self, rng: &mut impl Rng, act: &mut [f32]) {
        let n = self.grid.n_actions();
        for row in act.chunks_exact_mut(self.grid.act_dim()) {
            self.grid.action_of(rng.random_range(0..n), row);
        }
    }

    /// Replaces each row of the served greedy actions by a uniformly random discrete
    /// one with probability ε. Fails (naming the row and value) if a served action is
    /// not on the grid: the inference server is not serving this Double DQN.
    pub fn explore(&self, rng: &mut impl Rng, act: &mut [f32]) -> Result<(), String> {
        let (n, eps) = (self.grid.n_actions(), self.schedule.epsilon());
        for (i, row) in act.chunks_exact_mut(self.grid.act_dim()).enumerate() {
            if self.grid.exact_index(row).is_none() {
                return Err(format!(
                    "the inference server answered row {i} with {row:?}, which is not on the Double DQN \
                     action grid ({} values per dimension): is it serving algo.kind = ddqn with \
                     algo.ddqn.bins = {}?",
                    self.grid.bins(),
                    self.grid.bins()
                ));
            }
            if rng.random::<f32>() < eps {
                self.grid.action_of(rng.random_range(0..n), row);
            }
        }
        Ok(())
    }
}

/// The actions of one step: uniformly random for the first `random_steps` env steps
/// of this actor, then the served policy's plus this actor's exploration. Owns the
/// actor's seeded RNG, so a run's draws come in one fixed order.
#[derive(Debug, Clone)]
pub struct Explorer {
    sigma: f32,
    eps_greedy: Option<EpsilonGreedy>,
    /// `GaussianEpsilon`: the per-env ε.
    cont_eps: Option<ContinuousEpsilon>,
    /// The noise schedule and each env's finished episodes (its noise scale is
    /// `anneal.scale_at(episodes[env])`).
    anneal: NoiseAnneal,
    episodes: Vec<u64>,
    act_dim: usize,
    rng: ChaCha8Rng,
    random_steps: u64,
}

impl Explorer {
    /// `sigma` is this actor's σ_i (Gaussian); `start_episodes` (the actor's, spread
    /// evenly over its `envs`) continues the ε and noise schedules; `act_dim` must
    /// match a Double DQN grid.
    pub fn new(
        kind: Exploration,
        sigma: f32,
        seed: u64,
        random_steps: u64,
        start_episodes: u64,
        envs: usize,
        act_dim: usize,
    ) -> Result<Self, String> {
        if !(sigma.is_finite() && sigma >= 0.0) {
            return Err(format!("exploration noise sigma {sigma}: must be a finite number >= 0"));
        }
        let per_env = start_episodes / envs.max(1) as u64;
        let (mut anneal, mut cont_eps, mut eps_greedy) = (NoiseAnneal::default(), None, None);
        match kind {
            Exploration::Gaussian { anneal: a } => anneal = a,
            Exploration::GaussianEpsilon { schedule, anneal: a } => {
                anneal = a;
                cont_eps = Some(continuing(schedule, envs, per_env));
            }
            Exploration::EpsilonGreedy { grid, schedule } => {
                if grid.act_dim() != act_dim {
                    return Err(format!(
                        "the Double DQN action grid has {} dimensions, the env's actions {act_dim}",
                        grid.act_dim()
                    ));
                }
                eps_greedy = Some(EpsilonGreedy::continuing(grid, schedule, start_episodes));
            }
        }
        let episodes = vec![per_env; envs];
        let rng = ChaCha8Rng::seed_from_u64(seed);
        Ok(Explorer { sigma, eps_greedy, cont_eps, anneal, episodes, act_dim, rng, random_steps })
    }

    /// Whether the step after `env_steps` steps still takes random actions.
    pub fn warming_up(&self, env_steps: u64) -> bool {
        env_steps < self.random_steps
    }

    /// Uniformly random actions (on the grid for Double DQN) for every row of `act`.
    pub fn random(&mut self, act: &mut [f32]) {
        match &self.eps_greedy {
            None => act.iter_mut().for_each(|a| *a = self.rng.random_range(-1.0..=1.0)),
            Some(e) => e.random(&mut self.rng, act),
        }
    }

    /// This actor's exploration around the served actions `act`: the rows of envs
    /// `first_env..` (a pipelined group's share, or all envs).
    pub fn explore(&mut self, first_env: usize, act: &mut [f32]) -> Result<(), String> {
        let rows = act.len() / self.act_dim.max(1);
        if first_env + rows > self.episodes.len() {
            return Err(format!(
                "actions for envs {first_env}..{} of an actor with {} envs",
                first_env + rows,
                self.episodes.len()
            ));
        }
        match &self.eps_greedy {
            None => {
                let groups = act.chunks_exact_mut(self.act_dim.max(1));
                for (row, &episodes) in groups.zip(&self.episodes[first_env..]) {
                    let sigma = self.sigma * self.anneal.scale_at(episodes);
                    for a in row.iter_mut() {
                        let z: f32 = StandardNormal.sample(&mut self.rng);
                        *a = (*a + sigma * z).clamp(-1.0, 1.0);
                    }
                }
                if let Some(e) = &mut self.cont_eps {
                    for (i, row) in act.chunks_exact_mut(self.act_dim.max(1)).enumerate() {
                        e.apply(first_env + i, &mut self.rng, row);
                    }
                }
                Ok(())
            }
            Some(e) => e.explore(&mut self.rng, act),
        }
    }

    /// The episode of env `env` ended (ε decays: Double DQN's per actor, the
    /// continuous ε-greedy's per env; the noise scale follows its schedule per env).
    pub fn end_episode(&mut self, env: usize) {
        if let Some(e) = &mut self.eps_greedy {
            e.end_episode();
        }
        if let Some(e) = &mut self.cont_eps
            && env < e.envs()
        {
            e.end_episode(env);
        }
        if let Some(n) = self.episodes.get_mut(env) {
            *n += 1;
        }
    }

    /// ε now (Double DQN; the continuous ε-greedy: env 0's), `None` with Gaussian noise.
    pub fn epsilon(&self) -> Option<f32> {
        match (&self.eps_greedy, &self.cont_eps) {
            (Some(e), _) => Some(e.epsilon()),
            (None, Some(e)) => Some(e.epsilon(0)),
            (None, None) => None,
        }
    }

    /// This actor's σ_i before the schedule's scale.
    pub fn sigma(&self) -> f32 {
        self.sigma
    }

    /// Env 0's noise scale now (`roam_rl::noise_anneal`).
    pub fn noise_scale(&self) -> f32 {
        self.episodes.first().map_or(1.0, |&n| self.anneal.scale_at(n))
    }

    pub fn random_steps(&self) -> u64 {
        self.random_steps
    }
}

/// The continuous ε-greedy of `envs` envs after `per_env` episodes of each (a
/// restarted actor).
fn continuing(cfg: EpsilonConfig, envs: usize, per_env: u64) -> ContinuousEpsilon {
    let mut e = ContinuousEpsilon::new(cfg, envs);
    let per_env = per_env.min(10_000);
    for i in 0..envs {
        for _ in 0..per_env {
            e.end_episode(i);
        }
    }
    e
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use roam_rl::ddqn::DdqnConfig;

    fn eg(start: f32) -> EpsilonGreedy {
        let cfg =
            DdqnConfig { epsilon_start: start, epsilon_decay: 0.5, epsilon_min: 0.1, ..Default::default() };
        EpsilonGreedy::new(ActionGrid::new(3, 2), EpsilonSchedule::new(&cfg))
    }

    #[test]
    fn a_continuing_actor_resumes_the_schedule() {
        let cfg = DdqnConfig::default(); // ε 1, × 0.96 per episode, floor
        let grid = ActionGrid::new(3, 2);
        let mut fresh = EpsilonGreedy::new(grid, EpsilonSchedule::new(&cfg));
        for _ in 0..30 {
            fresh.end_episode();
        }
        let continued = EpsilonGreedy::continuing(grid, EpsilonSchedule::new(&cfg), 30);
        assert_eq!(continued.epsilon(), fresh.epsilon());
        assert!((continued.epsilon() - 0.96f32.powi(30)).abs() < 1e-5);
        // Far past the floor: the floor, and no billion-step loop.
        let floor = EpsilonGreedy::continuing(grid, EpsilonSchedule::new(&cfg), u64::MAX);
        assert_eq!(floor.epsilon(), cfg.epsilon_min);
        assert_eq!(EpsilonGreedy::continuing(grid, EpsilonSchedule::new(&cfg), 0).epsilon(), 1.0);
    }

    #[test]
    fn epsilon_decays_per_episode_to_its_floor() {
        let mut e = eg(0.8);
        assert_eq!(e.epsilon(), 0.8);
        e.end_episode();
        assert!((e.epsilon() - 0.4).abs() < 1e-7);
        e.end_episode();
        e.end_episode();
        assert!((e.epsilon() - 0.1).abs() < 1e-7, "0.8·0.5³ = 0.1 is the floor");
        e.end_episode();
        assert!((e.epsilon() - 0.1).abs() < 1e-7);
    }

    #[test]
    fn greedy_rows_are_kept_with_probability_one_minus_epsilon() {
        let g = ActionGrid::new(3, 2);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut served = [0.0f32; 2];
        g.action_of(4, &mut served); // (0, 0)
        for (eps, lo, hi) in [(0.0, 1.0, 1.0), (1.0, 0.0, 0.2), (0.3, 0.68, 0.82)] {
            let e = eg(eps);
            let rows = 2000;
            let mut act: Vec<f32> = served.iter().copied().cycle().take(rows * 2).collect();
            e.explore(&mut rng, &mut act).unwrap();
            assert!(act.chunks_exact(2).all(|a| g.exact_index(a).is_some()));
            // A random action equals the greedy one 1/9 of the time.
            let kept = act.chunks_exact(2).filter(|a| *a == served).count() as f64 / rows as f64;
            let want = (1.0 - eps as f64) + eps as f64 / 9.0;
            assert!((lo..=hi).contains(&kept), "ε {eps}: kept {kept}, expected ≈ {want}");
        }
        let mut warm = vec![0.0; 900 * 2];
        eg(1.0).random(&mut rng, &mut warm);
        let mut seen = [0usize; 9];
        for a in warm.chunks_exact(2) {
            seen[g.exact_index(a).unwrap()] += 1;
        }
        assert!(seen.iter().all(|&c| (60..=140).contains(&c)), "{seen:?}");
    }

    #[test]
    fn continuous_epsilon_is_per_env() {
        let schedule = EpsilonConfig { start: 1.0, decay: 0.0, min: 0.0 };
        let kind = Exploration::GaussianEpsilon { schedule, anneal: NoiseAnneal::default() };
        let mut x = Explorer::new(kind, 1e-6, 3, 0, 0, 2, 2).unwrap();
        let mut act = [0.25f32; 4]; // two envs
        x.explore(0, &mut act).unwrap();
        assert!(act.iter().all(|a| (a - 0.25).abs() > 1e-3), "ε = 1: both rows random: {act:?}");
        x.end_episode(0); // env 0's ε drops to 0, env 1's stays 1
        for _ in 0..20 {
            let mut act = [0.25f32; 4];
            x.explore(0, &mut act).unwrap();
            assert!((act[0] - 0.25).abs() < 1e-3 && (act[1] - 0.25).abs() < 1e-3, "{act:?}");
            assert!((act[2] - 0.25).abs() > 1e-3, "{act:?}");
            // A pipelined group of env 1 alone: env 1's ε, not env 0's.
            let mut group = [0.25f32; 2];
            x.explore(1, &mut group).unwrap();
            assert!((group[0] - 0.25).abs() > 1e-3, "{group:?}");
        }
        assert_eq!(x.epsilon(), Some(0.0));
        let r = continuing(EpsilonConfig::default(), 4, 2);
        assert!((r.epsilon(3) - 0.96f32.powi(2)).abs() < 1e-6);
    }

    /// The spread of `rows` draws of one env's noise around 0.
    fn spread(x: &mut Explorer, env: usize, rows: usize) -> f64 {
        let mut sum2 = 0.0;
        for _ in 0..rows {
            let mut a = [0.0f32];
            x.explore(env, &mut a).unwrap();
            sum2 += (a[0] as f64).powi(2);
        }
        (sum2 / rows as f64).sqrt()
    }

    #[test]
    fn the_noise_anneals_per_env_and_a_restarted_actor_continues_it() {
        let anneal = NoiseAnneal { from_episode: 0, to_episode: 2, final_scale: 0.5 };
        let kind = Exploration::Gaussian { anneal };
        let mut x = Explorer::new(kind, 0.1, 7, 0, 0, 2, 1).unwrap();
        assert!((spread(&mut x, 1, 20_000) - 0.1).abs() < 0.005);
        x.end_episode(1);
        assert!((spread(&mut x, 1, 20_000) - 0.075).abs() < 0.004, "halfway");
        x.end_episode(1);
        x.end_episode(1);
        assert!((spread(&mut x, 1, 20_000) - 0.05).abs() < 0.003, "the floor");
        assert!((spread(&mut x, 0, 20_000) - 0.1).abs() < 0.005, "env 0 has finished no episode");
        // Four episodes of the actor's two envs: two each, at the floor already.
        let mut restarted = Explorer::new(kind, 0.1, 7, 0, 4, 2, 1).unwrap();
        assert_eq!(restarted.noise_scale(), 0.5);
        assert!((spread(&mut restarted, 0, 20_000) - 0.05).abs() < 0.003);
        assert!(Explorer::new(kind, f32::NAN, 7, 0, 0, 2, 1).unwrap_err().contains("sigma NaN"));
        let e = restarted.explore(1, &mut [0.0, 0.0]).unwrap_err();
        assert_eq!(e, "actions for envs 1..3 of an actor with 2 envs");
    }

    #[test]
    fn an_off_grid_served_action_is_an_error() {
        let mut act = [0.0, 0.3];
        let e = eg(0.0).explore(&mut ChaCha8Rng::seed_from_u64(0), &mut act).unwrap_err();
        assert!(e.contains("algo.kind = ddqn") && e.contains("row 0"), "{e}");
    }
}
