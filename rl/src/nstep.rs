//! n-step returns (Sutton & Barto §7.1; Rainbow, Ape-X, R2D2): a transition that
//! spans up to `n` env steps, `(s_t, a_t, Σ_{k<m} γ^k r_{t+k}, s_{t+m}, terminated)`
//! with `m <= n` steps, whose TD target bootstraps with `γ^m` instead of `γ`
//! (`update::td_targets`). It propagates a sparse reward — eq. 19's arrival bonus —
//! `n` times further back per update than a one-step transition.
//!
//! [`NStep`] turns each env's stream of one-step transitions into n-step ones, where
//! transitions are made: the actor's K envs (`roam_actor`) and the single-process
//! trainer (`trainer`). Per env it holds the last `n − 1` steps in a ring; a full
//! window emits its oldest step with the `n`-step return; an episode end emits every
//! pending step with the return to the end (`m < n`: exact, a terminal ends the sum,
//! a timeout bootstraps from the final observation with `γ^m`); [`NStep::flush_all`]
//! does the same for every env when the producer stops, so no step is lost. With
//! `n = 1` a step is emitted unchanged, as a one-step transition. Each emitted
//! [`Transition`] comes with whether its episode ended by its time limit at
//! `next_obs` (not terminal: the actor's `truncated` column).
//!
//! Pure computation, no allocation after [`NStep::new`] (`tests/no_allocation.rs`).

use crate::replay::Transition;

/// The pending steps of one env: a ring of `n` slots, `len` of them in use from `head`.
#[derive(Debug, Clone)]
struct Window {
    obs: Vec<f32>,
    action: Vec<f32>,
    reward: Vec<f32>,
    head: usize,
    len: usize,
}

/// The n-step accumulator of `envs` envs.
#[derive(Debug, Clone)]
pub struct NStep {
    n: usize,
    gamma: f32,
    obs_dim: usize,
    act_dim: usize,
    windows: Vec<Window>,
    /// The last `next_obs` each env saw: what a flush at shutdown bootstraps from.
    last_next: Vec<f32>,
}

impl NStep {
    /// An accumulator of `n >= 1` steps with discount `gamma` for `envs` envs.
    pub fn new(n: usize, gamma: f32, envs: usize, obs_dim: usize, act_dim: usize) -> Self {
        assert!(n >= 1, "n-step returns need n >= 1");
        let window = Window {
            obs: vec![0.0; n * obs_dim],
            action: vec![0.0; n * act_dim],
            reward: vec![0.0; n],
            head: 0,
            len: 0,
        };
        NStep {
            n,
            gamma,
            obs_dim,
            act_dim,
            windows: vec![window; envs],
            last_next: vec![0.0; envs * obs_dim],
        }
    }

    /// Steps env `env` has pending (emitted later, by a full window or an episode end).
    pub fn pending(&self, env: usize) -> usize {
        self.windows[env].len
    }

    /// Records env `env`'s step `(obs, action, reward, next_obs)`, which ended its
    /// episode when `terminated` or `truncated`, and calls `emit` for each n-step
    /// transition that is complete now, oldest first.
    #[allow(clippy::too_many_arguments)]
    pub fn push(
        &mut self,
        env: usize,
        obs: &[f32],
        action: &[f32],
        reward: f32,
        next_obs: &[f32],
        terminated: bool,
        truncated: bool,
        mut emit: impl FnMut(Transition<'_>, bool),
    ) {
        let (n, od, ad) = (self.n, self.obs_dim, self.act_dim);
        let w = &mut self.windows[env];
        let slot = (w.head + w.len) % n;
        w.obs[slot * od..(slot + 1) * od].copy_from_slice(obs);
        w.action[slot * ad..(slot + 1) * ad].copy_from_slice(action);
        w.reward[slot] = reward;
        w.len += 1;
        self.last_next[env * od..(env + 1) * od].copy_from_slice(next_obs);
        if terminated || truncated {
            self.drain(env, terminated, truncated, &mut emit);
        } else if self.windows[env].len == n {
            self.emit_oldest(env, false, false, &mut emit);
        }
    }

    /// Emits every pending step of every env, bootstrapping from the last observation
    /// each reached (the producer stops; the episodes go on, so nothing is terminal).
    pub fn flush_all(&mut self, mut emit: impl FnMut(Transition<'_>, bool)) {
        for env in 0..self.windows.len() {
            self.drain(env, false, false, &mut emit);
        }
    }

    fn drain(
        &mut self,
        env: usize,
        terminated: bool,
        truncated: bool,
        emit: &mut impl FnMut(Transition<'_>, bool),
    ) {
        while self.windows[env].len > 0 {
            self.emit_oldest(env, terminated, truncated, emit);
        }
    }

    /// Emits the oldest pending step of `env` with the discounted sum of every pending
    /// reward, bootstrapping from the env's last `next_obs`, and drops it.
    fn emit_oldest(
        &mut self,
        env: usize,
        terminated: bool,
        truncated: bool,
        emit: &mut impl FnMut(Transition<'_>, bool),
    ) {
        let (n, od, ad) = (self.n, self.obs_dim, self.act_dim);
        let w = &mut self.windows[env];
        let mut ret = 0.0f32;
        let mut discount = 1.0f32;
        for k in 0..w.len {
            ret += discount * w.reward[(w.head + k) % n];
            discount *= self.gamma;
        }
        let h = w.head;
        let t = Transition {
            obs: &w.obs[h * od..(h + 1) * od],
            action: &w.action[h * ad..(h + 1) * ad],
            reward: ret,
            next_obs: &self.last_next[env * od..(env + 1) * od],
            terminated,
            steps: w.len as u32,
        };
        emit(t, truncated);
        w.head = (h + 1) % n;
        w.len -= 1;
    }
}

/// The range of an n-step return whose every step's reward lies in `[low, high]`:
/// a sum of `m <= n` discounted rewards, so `[min(low, low·G), max(high, high·G)]`
/// with `G = Σ_{k<n} γ^k`, widened by a few ulps for the f32 summation. What the
/// learner checks arriving rewards against when `replay.n_step > 1`.
pub fn return_range(low: f32, high: f32, n: usize, gamma: f32) -> (f32, f32) {
    if n <= 1 {
        return (low, high);
    }
    let g: f32 = (0..n).map(|k| gamma.powi(k as i32)).sum();
    let (lo, hi) = (low.min(low * g), high.max(high * g));
    let slack = 1e-5 * lo.abs().max(hi.abs()).max(1.0);
    (lo - slack, hi + slack)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Runs the accumulator on env 0 over `(reward, terminated, truncated)` steps whose
    /// observation is the step index, collecting `(obs, reward, next_obs, terminated, steps)`.
    fn run(n: usize, gamma: f32, steps: &[(f32, bool, bool)]) -> Vec<(f32, f32, f32, bool, u32)> {
        let mut acc = NStep::new(n, gamma, 1, 1, 1);
        let mut out = Vec::new();
        for (t, &(r, term, trunc)) in steps.iter().enumerate() {
            let (o, a, next) = ([t as f32], [0.5], [t as f32 + 1.0]);
            acc.push(0, &o, &a, r, &next, term, trunc, |x, _| {
                out.push((x.obs[0], x.reward, x.next_obs[0], x.terminated, x.steps))
            });
        }
        acc.flush_all(|x, _| out.push((x.obs[0], x.reward, x.next_obs[0], x.terminated, x.steps)));
        out
    }

    /// The reference: the return from `t` over at most `n` steps, stopping at an episode end.
    fn direct(n: usize, gamma: f32, steps: &[(f32, bool, bool)]) -> Vec<(f32, f32, f32, bool, u32)> {
        let ends: Vec<bool> = steps.iter().map(|s| s.1 || s.2).collect();
        (0..steps.len())
            .map(|t| {
                let mut m = 0;
                while t + m < steps.len() && m < n {
                    m += 1;
                    if ends[t + m - 1] {
                        break;
                    }
                }
                let ret = (0..m).map(|k| gamma.powi(k as i32) * steps[t + k].0).sum();
                (t as f32, ret, (t + m) as f32, steps[t + m - 1].1, m as u32)
            })
            .collect()
    }

    #[test]
    fn every_step_is_emitted_once_with_its_discounted_return() {
        let steps: Vec<(f32, bool, bool)> =
            (0..23).map(|t| ((t as f32 * 0.37).sin(), t == 6 || t == 19, t == 13)).collect();
        for n in [1, 2, 3, 5, 8] {
            let mut got = run(n, 0.9, &steps);
            got.sort_by(|a, b| a.0.total_cmp(&b.0));
            let want = direct(n, 0.9, &steps);
            assert_eq!(got.len(), want.len(), "n = {n}");
            for (g, w) in got.iter().zip(&want) {
                assert_eq!((g.0, g.2, g.3, g.4), (w.0, w.2, w.3, w.4), "n = {n}");
                assert!((g.1 - w.1).abs() < 1e-5, "n = {n}: return {} != {}", g.1, w.1);
            }
        }
    }

    #[test]
    fn one_step_is_the_step_itself() {
        let steps = [(1.5, false, false), (-2.0, true, false), (3.0, false, true)];
        let got = run(1, 0.99, &steps);
        assert_eq!(
            got,
            vec![(0.0, 1.5, 1.0, false, 1), (1.0, -2.0, 2.0, true, 1), (2.0, 3.0, 3.0, false, 1)]
        );
    }

    #[test]
    fn a_terminal_ends_the_sum_and_a_timeout_bootstraps() {
        // n = 3, a terminal at step 1: both pending steps are terminal, 2 and 1 steps long.
        let got = run(3, 0.5, &[(1.0, false, false), (4.0, true, false)]);
        assert_eq!(got, vec![(0.0, 3.0, 2.0, true, 2), (1.0, 4.0, 2.0, true, 1)]);
        let got = run(3, 0.5, &[(1.0, false, false), (4.0, false, true)]);
        assert_eq!(got, vec![(0.0, 3.0, 2.0, false, 2), (1.0, 4.0, 2.0, false, 1)]);
    }

    #[test]
    fn envs_accumulate_independently() {
        let mut acc = NStep::new(2, 1.0, 2, 1, 1);
        let mut out = Vec::new();
        let mut push = |acc: &mut NStep, env: usize, o: f32, r: f32| {
            acc.push(env, &[o], &[0.0], r, &[o + 1.0], false, false, |x, _| out.push((x.obs[0], x.reward)))
        };
        push(&mut acc, 0, 0.0, 1.0);
        push(&mut acc, 1, 10.0, 5.0);
        push(&mut acc, 0, 1.0, 2.0);
        push(&mut acc, 1, 11.0, 6.0);
        assert_eq!(out, vec![(0.0, 3.0), (10.0, 11.0)]);
        assert_eq!((acc.pending(0), acc.pending(1)), (1, 1));
    }

    #[test]
    fn the_return_range_covers_every_partial_sum() {
        assert_eq!(return_range(-1.0, 2.0, 1, 0.9), (-1.0, 2.0));
        let (lo, hi) = return_range(-1.0, 2.0, 3, 0.5);
        assert!(lo <= -1.75 && lo > -1.76 && (3.5..3.51).contains(&hi), "{lo} {hi}");
        // A non-negative low stays the one-step low (a one-step tail can end there).
        let (lo, hi) = return_range(0.5, 2.0, 3, 0.5);
        assert!(lo <= 0.5 && lo > 0.49 && hi >= 3.5, "{lo} {hi}");
    }
}
