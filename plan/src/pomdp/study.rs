//! The belief-space reduction study behind `orchestrator experiment pomdp`
//! (docs/paper.md §4, the paper's §3.1.1): on the corridor model ([`super::corridor`])
//! it measures what each of the paper's reductions buys and what it costs.
//!
//! * **Factored model**: numbers stored by the DBN against the flat model.
//! * **Pruning** (eqs. 14–17) along one simulated episode: `|ω(b)|` and `|ω'(b)|`
//!   against `|S|`, the multiply-adds of the pruned update against the plain one,
//!   and the largest difference between the two beliefs (pruning must change the
//!   work, never the belief).
//! * **Value-directed compression**: the lossless Krylov dimension, and VDC-NMF at
//!   each requested rank. For random conditional plans of depth `t`, the error of
//!   the compressed value `|b·α − b̃·α̃|` (with `b̃ = F b`) at every belief of the
//!   episode, against the eq. 18 bound `ε Σ_{k<t} (1−γ)^k` from the plan's local
//!   backup error `ε` (a theorem, so a violation is a bug); and the compressed
//!   belief update run on its own from `F b₀` with the episode's actions and
//!   observations: its `P(z|a,b)` and expected rewards against the exact ones.
//!
//! Pure computation; the command writes the CSV, the plot and the JSON.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use super::Pomdp;
use super::belief::{update_exact, update_pruned};
use super::compression::{
    Compression, Plan, VdcNmfConfig, accumulated_error_bound, alpha, alpha_compressed, local_backup_error,
    vdc_lossless, vdc_nmf,
};
use super::corridor::corridor;
use crate::error::PlanError;

/// What to measure.
#[derive(Debug, Clone, PartialEq)]
pub struct StudyConfig {
    /// Corridor cells (the model has `2 × length` states and `length` observations). Default `16`.
    pub length: usize,
    /// VDC-NMF ranks (compressed dimensions). Default `2, 4, 8, 12, 16` (16: the default corridor's lossless dimension).
    pub ranks: Vec<usize>,
    /// Random conditional plans evaluated per compression. Default `10`.
    pub plans: usize,
    /// Depth of those plans: the `t` of eq. 18. Default `3`.
    pub plan_depth: usize,
    /// Steps of the simulated episode. Default `40`.
    pub steps: usize,
    /// Lee–Seung sweeps of VDC-NMF. Default `2000`.
    pub nmf_iters: usize,
    pub seed: u64,
}

impl Default for StudyConfig {
    fn default() -> Self {
        Self {
            length: 16,
            ranks: vec![2, 4, 8, 12, 16],
            plans: 10,
            plan_depth: 3,
            steps: 40,
            nmf_iters: 2000,
            seed: 0,
        }
    }
}

impl StudyConfig {
    /// Checks every field; the error names it and the allowed range.
    pub fn validate(&self) -> Result<(), PlanError> {
        if !(2..=64).contains(&self.length) {
            return Err(PlanError::config("length", self.length, "2..=64"));
        }
        if let Some(r) = self.ranks.iter().find(|&&r| r == 0 || r > 2 * self.length) {
            return Err(PlanError::config(
                "ranks",
                r,
                &format!("1..={} (the number of states)", 2 * self.length),
            ));
        }
        if !(1..=1000).contains(&self.plans) {
            return Err(PlanError::config("plans", self.plans, "1..=1000"));
        }
        // Plans branch on every observation: depth t has length^(t−1) leaves.
        if !(1..=4).contains(&self.plan_depth) {
            return Err(PlanError::config("plan_depth", self.plan_depth, "1..=4"));
        }
        if !(1..=10_000).contains(&self.steps) {
            return Err(PlanError::config("steps", self.steps, "1..=10000"));
        }
        if !(1..=100_000).contains(&self.nmf_iters) {
            return Err(PlanError::config("nmf_iters", self.nmf_iters, "1..=100000"));
        }
        Ok(())
    }
}

/// One step of the simulated episode.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EpisodeStep {
    pub t: usize,
    pub action: usize,
    pub observation: usize,
    /// `|ω(b)|` (eq. 14) of the belief the step starts from.
    pub omega: usize,
    /// `|ω'(b)|` (eq. 15).
    pub omega_next: usize,
    /// Multiply-adds of the plain update over all of `S`, and of the pruned one.
    pub madds_plain: usize,
    pub madds_pruned: usize,
    /// Largest `|b'_pruned(s) − b'_plain(s)|`.
    pub belief_difference: f64,
}

/// One compression's figures.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CompressionRow {
    /// `"lossless"` (orthonormal Krylov basis) or `"vdc-nmf"`.
    pub method: String,
    /// The rank asked for (`None` for lossless).
    pub rank: Option<usize>,
    /// Compressed dimension `l`.
    pub dim: usize,
    /// Why the compression could not be built (then every figure below is NaN / 0).
    pub error: Option<String>,
    /// Largest local backup error `ε` over the plans.
    pub eps: f64,
    /// Largest eq. 18 bound over the plans.
    pub bound: f64,
    /// Largest `|b·α − b̃·α̃|` over plans and the episode's beliefs.
    pub value_error: f64,
    /// The plans' value range (largest max α − min α over the plans).
    pub value_range: f64,
    /// `value_error / value_range`.
    pub value_error_rel: f64,
    /// Plan/belief pairs whose value error exceeded their plan's bound (must be 0).
    pub bound_violations: usize,
    /// Steps the compressed update tracked before its `P(z|a,b)` left (0, 1].
    pub tracked_steps: usize,
    /// Largest `|P(z|a,b) − P̃(z|a,b̃)|` over the tracked steps.
    pub pz_error: f64,
    /// Largest expected-reward error over the tracked steps and all actions, over the reward range.
    pub reward_error_rel: f64,
    /// Multiply-adds of one compressed update (`l² + l`).
    pub update_madds: usize,
}

/// Everything the study measured.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Study {
    pub n_states: usize,
    pub n_actions: usize,
    pub n_obs: usize,
    /// Numbers stored by the factored model and by the flat one.
    pub factored_parameters: usize,
    pub flat_parameters: usize,
    pub episode: Vec<EpisodeStep>,
    pub rows: Vec<CompressionRow>,
}

impl Study {
    /// Mean `|ω(b)|` over the episode.
    pub fn mean_omega(&self) -> f64 {
        self.episode.iter().map(|s| s.omega as f64).sum::<f64>() / self.episode.len().max(1) as f64
    }
    /// Pruned over plain multiply-adds, summed over the episode.
    pub fn pruned_work_share(&self) -> f64 {
        let (p, f) = self.episode.iter().fold((0, 0), |(p, f), s| (p + s.madds_pruned, f + s.madds_plain));
        p as f64 / f.max(1) as f64
    }
    /// Largest pruned-vs-plain belief difference over the episode.
    pub fn max_belief_difference(&self) -> f64 {
        self.episode.iter().map(|s| s.belief_difference).fold(0.0, f64::max)
    }
}

/// Runs the study (module docs).
pub fn run_study(cfg: &StudyConfig) -> Result<Study, PlanError> {
    cfg.validate()?;
    let model = corridor(cfg.length);
    let (factored_parameters, flat_parameters) = model.parameter_count();
    let p = model.flatten()?;
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let (episode, beliefs, steps) = simulate(&p, cfg, &mut rng);

    let mut pick_rng = ChaCha8Rng::seed_from_u64(cfg.seed.wrapping_add(1));
    let mut pick = || pick_rng.random_range(0..p.n_actions);
    let plans: Vec<Plan> = (0..cfg.plans).map(|_| Plan::full(&p, cfg.plan_depth, &mut pick)).collect();
    let exact: Vec<Vec<f64>> = plans.iter().map(|plan| alpha(&p, plan)).collect();

    let mut rows = vec![measure(&p, "lossless", None, vdc_lossless(&p), &plans, &exact, &beliefs, &steps)];
    for &rank in &cfg.ranks {
        let c = vdc_nmf(
            &p,
            &VdcNmfConfig { rank, iters: cfg.nmf_iters, seed: cfg.seed, ..VdcNmfConfig::new(rank) },
        );
        rows.push(measure(&p, "vdc-nmf", Some(rank), c, &plans, &exact, &beliefs, &steps));
    }
    Ok(Study {
        n_states: p.n_states,
        n_actions: p.n_actions,
        n_obs: p.n_obs,
        factored_parameters,
        flat_parameters,
        episode,
        rows,
    })
}

/// Samples an episode from the true model: the robot starts in cell 0 (light
/// unknown: the belief is 50/50 over it), heads right w.p. 0.8, else left or
/// stays. Returns the per-step pruning figures, the beliefs `b₀ … b_T` and the
/// `(a, z)` sequence.
#[allow(clippy::type_complexity)]
fn simulate(
    p: &Pomdp,
    cfg: &StudyConfig,
    rng: &mut ChaCha8Rng,
) -> (Vec<EpisodeStep>, Vec<Vec<f64>>, Vec<(usize, usize)>) {
    let mut state = p.state_index(&[0, 0]);
    let mut b = vec![0.0; p.n_states];
    b[p.state_index(&[0, 0])] = 0.5;
    b[p.state_index(&[0, 1])] = 0.5;
    let mut beliefs = vec![b.clone()];
    let (mut episode, mut steps) = (Vec::new(), Vec::new());
    let draw = |rng: &mut ChaCha8Rng, probs: &mut dyn Iterator<Item = (usize, f64)>| {
        let u: f64 = rng.random();
        let mut acc = 0.0;
        let mut last = 0;
        for (i, w) in probs {
            acc += w;
            last = i;
            if u < acc {
                return i;
            }
        }
        last
    };
    for t in 0..cfg.steps {
        let u: f64 = rng.random();
        let a = if u < 0.8 {
            1
        } else if u < 0.9 {
            0
        } else {
            2
        };
        state = draw(rng, &mut p.trans[a][state].iter().copied());
        let z = draw(rng, &mut (0..p.n_obs).map(|z| (z, p.obs[a][(state, z)])));
        let (plain, _) = update_exact(p, &b, a, z).expect("an observation the true state emitted has P > 0");
        let (pruned, _, stats) = update_pruned(p, &b, a, z).expect("same observation");
        let nnz =
            |states: &mut dyn Iterator<Item = usize>| states.map(|s| p.trans[a][s].len()).sum::<usize>();
        let support: Vec<usize> = super::belief::omega(p, &b);
        episode.push(EpisodeStep {
            t,
            action: a,
            observation: z,
            omega: stats.omega,
            omega_next: stats.omega_next,
            madds_plain: nnz(&mut (0..p.n_states)) + p.n_states,
            madds_pruned: nnz(&mut support.iter().copied()) + stats.omega_next,
            belief_difference: plain.iter().zip(&pruned).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max),
        });
        steps.push((a, z));
        b = plain;
        beliefs.push(b.clone());
    }
    (episode, beliefs, steps)
}

#[allow(clippy::too_many_arguments)]
fn measure(
    p: &Pomdp,
    method: &str,
    rank: Option<usize>,
    compression: Result<Compression, PlanError>,
    plans: &[Plan],
    exact: &[Vec<f64>],
    beliefs: &[Vec<f64>],
    steps: &[(usize, usize)],
) -> CompressionRow {
    let mut row = CompressionRow {
        method: method.into(),
        rank,
        dim: rank.unwrap_or(0),
        error: None,
        eps: f64::NAN,
        bound: f64::NAN,
        value_error: f64::NAN,
        value_range: f64::NAN,
        value_error_rel: f64::NAN,
        bound_violations: 0,
        tracked_steps: 0,
        pz_error: f64::NAN,
        reward_error_rel: f64::NAN,
        update_madds: 0,
    };
    let c = match compression {
        Ok(c) => c,
        Err(e) => {
            row.error = Some(e.to_string());
            return row;
        }
    };
    let l = c.dim();
    row.dim = l;
    row.update_madds = l * l + l;
    let dot = |x: &[f64], y: &[f64]| x.iter().zip(y).map(|(a, b)| a * b).sum::<f64>();
    let compressed_beliefs: Vec<Vec<f64>> = beliefs.iter().map(|b| c.compress(b)).collect();
    let (mut eps, mut bound, mut err, mut span) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for (plan, a) in plans.iter().zip(exact) {
        let e = local_backup_error(p, &c, plan);
        let bd = accumulated_error_bound(e, 1.0 - p.discount, plan.depth());
        let at = alpha_compressed(&c, p.discount, plan);
        for (b, bt) in beliefs.iter().zip(&compressed_beliefs) {
            let d = (dot(a, b) - dot(&at, bt)).abs();
            if d > bd + 1e-9 {
                row.bound_violations += 1;
            }
            err = err.max(d);
        }
        let hi = a.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let lo = a.iter().copied().fold(f64::INFINITY, f64::min);
        (eps, bound, span) = (eps.max(e), bound.max(bd), span.max(hi - lo));
    }
    (row.eps, row.bound, row.value_error, row.value_range) = (eps, bound, err, span);
    row.value_error_rel = err / span.max(1e-12);

    // The compressed update on its own, from F b₀.
    let all_rewards = p.reward.iter().flatten().copied();
    let (rmin, rmax) =
        all_rewards.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), r| (lo.min(r), hi.max(r)));
    let mut bt = compressed_beliefs[0].clone();
    let (mut pz_err, mut r_err) = (0.0f64, 0.0f64);
    for (t, &(a, z)) in steps.iter().enumerate() {
        let Some((_, pz)) = update_exact(p, &beliefs[t], a, z) else { break };
        let Some((next, pzt)) = c.update(&bt, a, z) else { break };
        if !(pzt.is_finite() && pzt <= 1.0 + 1e-6) {
            break;
        }
        pz_err = pz_err.max((pz - pzt).abs());
        for act in 0..p.n_actions {
            let r = dot(&p.reward[act], &beliefs[t + 1]);
            r_err = r_err.max((r - c.expected_reward(&next, act)).abs());
        }
        row.tracked_steps += 1;
        bt = next;
    }
    row.pz_error = pz_err;
    row.reward_error_rel = r_err / (rmax - rmin).max(1e-12);
    row
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small() -> StudyConfig {
        StudyConfig {
            length: 8,
            ranks: vec![2, 4],
            plans: 3,
            plan_depth: 3,
            steps: 15,
            nmf_iters: 500,
            seed: 3,
        }
    }

    #[test]
    fn pruning_changes_the_work_not_the_belief() {
        let s = run_study(&small()).unwrap();
        assert_eq!((s.n_states, s.n_actions, s.n_obs), (16, 3, 8));
        assert!(s.factored_parameters < s.flat_parameters / 2);
        assert_eq!(s.episode.len(), 15);
        assert!(s.max_belief_difference() < 1e-12, "{}", s.max_belief_difference());
        // From a known start the support stays a few cells wide: less work than the plain update.
        assert!(s.mean_omega() < s.n_states as f64, "{}", s.mean_omega());
        assert!(s.pruned_work_share() < 1.0, "{}", s.pruned_work_share());
        for e in &s.episode {
            assert!(e.omega <= s.n_states && e.omega_next <= s.n_states && e.madds_pruned <= e.madds_plain);
        }
    }

    #[test]
    fn lossless_is_exact_and_every_value_error_is_within_eq18() {
        let s = run_study(&small()).unwrap();
        let lossless = &s.rows[0];
        assert_eq!(lossless.method, "lossless");
        // The flickering light never matters: at most one dimension per cell.
        assert!(lossless.dim <= 8, "{}", lossless.dim);
        assert!(lossless.value_error_rel < 1e-6, "{lossless:?}");
        assert_eq!(lossless.tracked_steps, 15);
        assert!(lossless.pz_error < 1e-6 && lossless.reward_error_rel < 1e-6, "{lossless:?}");
        for r in &s.rows {
            assert!(r.error.is_none(), "{r:?}");
            assert_eq!(r.bound_violations, 0, "{r:?}");
            assert!(r.value_error <= r.bound + 1e-9, "{r:?}");
        }
        // Rank 2 of a ≥ 5-dimensional value space loses something.
        assert!(s.rows[1].value_error_rel > 1e-3, "{:?}", s.rows[1]);
    }

    #[test]
    fn bad_settings_are_named() {
        let e = run_study(&StudyConfig { ranks: vec![0], ..small() }).unwrap_err().to_string();
        assert!(e.contains("`ranks` = 0"), "{e}");
        let e = run_study(&StudyConfig { plan_depth: 9, ..small() }).unwrap_err().to_string();
        assert!(e.contains("`plan_depth` = 9") && e.contains("1..=4"), "{e}");
    }
}
