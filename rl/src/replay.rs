//! Uniform experience replay (docs/paper.md §5, DDPG's "experience playback"): a ring
//! buffer over flat `f32` storage, one contiguous array per field, so inserting a
//! transition copies a few floats and never allocates, and sampling gathers rows
//! into a preallocated [`Batch`].
//!
//! Many actors: the buffer has a plain `&mut self` API. The learner role owns one
//! buffer and its [`crate::rate_limiter::RateLimiter`] behind one `Mutex` (a push or
//! a sample holds the lock for microseconds: a memcpy of a few hundred floats per
//! row), and actors' transition batches go through [`Replay::push`]. One lock keeps
//! the samples-per-insert accounting exact; if it ever shows up in profiles, shard
//! into several buffers with one limiter each.
//!
//! Prioritized sampling (`replay.priority.alpha > 0`, [`crate::priority`]): the
//! buffer keeps a sum tree of priorities beside the rows, [`Replay::sample`] draws
//! by it and fills the batch's importance weights, and [`Replay::update_priorities`]
//! takes the update's TD errors back. Without it the buffer is uniform.
//!
//! Checkpoints: [`Replay::state`] gives the stored transitions as tensors for
//! [`crate::checkpoint::save`], and [`Replay::restore`] pushes them back, oldest
//! first, through the same checks as any transition.

use crate::checkpoint::{Checkpoint, CheckpointError, TensorRef};
use crate::priority::{Priorities, PriorityConfig};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeMap;

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ReplayError {
    #[error("transition field `{field}` has {got} values, the buffer stores {expected}")]
    Dim { field: &'static str, expected: usize, got: usize },
    #[error("transition field `{field}` holds a non-finite value")]
    NonFinite { field: &'static str },
    #[error("cannot sample from an empty replay buffer")]
    Empty,
    #[error("replay capacity must be at least 1")]
    ZeroCapacity,
    #[error("a transition spans {0} env steps; it must span at least 1")]
    ZeroSteps(u32),
}

/// One transition `(s, a, r, s', terminated)` spanning `steps` env steps (`1`, or
/// an n-step transition of [`crate::nstep`]: `r` is the discounted return over the
/// steps and the target bootstraps with `γ^steps`). A truncated (timeout) step is
/// stored with `terminated = false`: its target still bootstraps.
#[derive(Debug, Clone, Copy)]
pub struct Transition<'a> {
    pub obs: &'a [f32],
    pub action: &'a [f32],
    pub reward: f32,
    pub next_obs: &'a [f32],
    pub terminated: bool,
    pub steps: u32,
}

/// A sampled minibatch, row-major; `done[i]` is 1.0 for a true terminal, else 0.0;
/// `steps[i]` the env steps transition `i` spans (its bootstrap is `γ^steps[i]`).
/// `slot[i]` is the replay slot row `i` came from and, when `weighted` (a
/// prioritized draw), `weight[i]` its importance weight; otherwise the weights are 1.
#[derive(Debug, Clone)]
pub struct Batch {
    pub size: usize,
    pub obs_dim: usize,
    pub act_dim: usize,
    pub obs: Vec<f32>,
    pub action: Vec<f32>,
    pub reward: Vec<f32>,
    pub next_obs: Vec<f32>,
    pub done: Vec<f32>,
    pub steps: Vec<f32>,
    pub slot: Vec<usize>,
    pub weight: Vec<f32>,
    pub weighted: bool,
}

impl Batch {
    pub fn new(size: usize, obs_dim: usize, act_dim: usize) -> Self {
        Self {
            size,
            obs_dim,
            act_dim,
            obs: vec![0.0; size * obs_dim],
            action: vec![0.0; size * act_dim],
            reward: vec![0.0; size],
            next_obs: vec![0.0; size * obs_dim],
            done: vec![0.0; size],
            steps: vec![1.0; size],
            slot: vec![0; size],
            weight: vec![1.0; size],
            weighted: false,
        }
    }

    /// The importance weights of a prioritized draw, `None` for a uniform one.
    pub fn weights(&self) -> Option<&[f32]> {
        self.weighted.then_some(&self.weight[..])
    }
}

/// The ring buffer.
#[derive(Debug, Clone)]
pub struct Replay {
    capacity: usize,
    obs_dim: usize,
    act_dim: usize,
    len: usize,
    next: usize,
    obs: Vec<f32>,
    action: Vec<f32>,
    reward: Vec<f32>,
    next_obs: Vec<f32>,
    terminated: Vec<f32>,
    steps: Vec<f32>,
    rng: ChaCha8Rng,
    inserted: u64,
    priorities: Option<Priorities>,
}

fn check(field: &'static str, x: &[f32], expected: usize) -> Result<(), ReplayError> {
    if x.len() != expected {
        return Err(ReplayError::Dim { field, expected, got: x.len() });
    }
    if !x.iter().all(|v| v.is_finite()) {
        return Err(ReplayError::NonFinite { field });
    }
    Ok(())
}

/// Bytes one stored transition takes: `obs` and `next_obs` (`obs_dim` f32 each),
/// `action` (`act_dim` f32), `reward`, `terminated` and `steps` (one f32 each).
pub fn row_bytes(obs_dim: usize, act_dim: usize) -> u64 {
    (2 * obs_dim as u64 + act_dim as u64 + 3) * 4
}

/// Bytes [`Replay::new`] allocates for `capacity` transitions (saturating), checked
/// against the memory there is before the buffer is made.
pub fn replay_bytes(capacity: usize, obs_dim: usize, act_dim: usize) -> u64 {
    (capacity as u128 * row_bytes(obs_dim, act_dim) as u128).min(u64::MAX as u128) as u64
}

impl Replay {
    /// A buffer of `capacity` transitions; all storage is allocated here. `seed`
    /// fixes the sampling stream.
    pub fn new(capacity: usize, obs_dim: usize, act_dim: usize, seed: u64) -> Result<Self, ReplayError> {
        if capacity == 0 {
            return Err(ReplayError::ZeroCapacity);
        }
        Ok(Self {
            capacity,
            obs_dim,
            act_dim,
            len: 0,
            next: 0,
            obs: vec![0.0; capacity * obs_dim],
            action: vec![0.0; capacity * act_dim],
            reward: vec![0.0; capacity],
            next_obs: vec![0.0; capacity * obs_dim],
            terminated: vec![0.0; capacity],
            steps: vec![1.0; capacity],
            rng: ChaCha8Rng::seed_from_u64(seed),
            inserted: 0,
            priorities: None,
        })
    }

    /// Samples by priority from now on ([`crate::priority`]) when `cfg.alpha > 0`;
    /// with `alpha = 0` the buffer stays uniform. Call before the first push.
    pub fn with_priorities(mut self, cfg: PriorityConfig) -> Self {
        self.priorities = cfg.enabled().then(|| Priorities::new(self.capacity, cfg));
        self
    }

    /// Whether [`Replay::sample`] draws by priority.
    pub fn prioritized(&self) -> bool {
        self.priorities.is_some()
    }

    /// Hands the `|δ|` of the rows of `batch` (the agent's
    /// [`crate::agent::Agent::td_errors`] after updating on it) back as their
    /// slots' priorities; a no-op for a uniform buffer. Call before the next push,
    /// so every slot still holds the row that was sampled.
    pub fn update_priorities(&mut self, batch: &Batch, td_abs: &[f32]) {
        if let Some(p) = &mut self.priorities {
            p.update(&batch.slot[..batch.size], &td_abs[..batch.size]);
        }
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Transitions inserted since creation (including overwritten ones).
    pub fn inserted(&self) -> u64 {
        self.inserted
    }

    /// Stores a transition, overwriting the oldest once full. Rejects wrong
    /// dimensions, non-finite numbers (they would poison the networks) and a
    /// transition of no steps.
    pub fn push(&mut self, t: Transition<'_>) -> Result<(), ReplayError> {
        if t.steps == 0 {
            return Err(ReplayError::ZeroSteps(t.steps));
        }
        check("obs", t.obs, self.obs_dim)?;
        check("action", t.action, self.act_dim)?;
        check("next_obs", t.next_obs, self.obs_dim)?;
        check("reward", std::slice::from_ref(&t.reward), 1)?;
        let i = self.next;
        let (o, a) = (self.obs_dim, self.act_dim);
        self.obs[i * o..(i + 1) * o].copy_from_slice(t.obs);
        self.action[i * a..(i + 1) * a].copy_from_slice(t.action);
        self.next_obs[i * o..(i + 1) * o].copy_from_slice(t.next_obs);
        self.reward[i] = t.reward;
        self.terminated[i] = if t.terminated { 1.0 } else { 0.0 };
        self.steps[i] = t.steps as f32;
        if let Some(p) = &mut self.priorities {
            p.on_insert(i);
        }
        self.next = (i + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
        self.inserted += 1;
        Ok(())
    }

    /// Fills `batch` with `batch.size` transitions drawn with replacement: uniformly,
    /// or by priority with their importance weights when prioritized.
    pub fn sample(&mut self, batch: &mut Batch) -> Result<(), ReplayError> {
        if self.len == 0 {
            return Err(ReplayError::Empty);
        }
        assert!(
            batch.obs_dim == self.obs_dim && batch.act_dim == self.act_dim,
            "batch shape != replay shape"
        );
        let (o, a) = (self.obs_dim, self.act_dim);
        let size = batch.size;
        let by_priority = self.priorities.as_mut().is_some_and(|p| p.next_draw_prioritized());
        match &mut self.priorities {
            Some(p) if by_priority => {
                p.draw(&mut self.rng, self.len, &mut batch.slot[..size], &mut batch.weight[..size])
            }
            _ => {
                for s in &mut batch.slot[..size] {
                    *s = self.rng.random_range(0..self.len);
                }
            }
        }
        batch.weighted = by_priority;
        for r in 0..size {
            let i = batch.slot[r];
            batch.obs[r * o..(r + 1) * o].copy_from_slice(&self.obs[i * o..(i + 1) * o]);
            batch.next_obs[r * o..(r + 1) * o].copy_from_slice(&self.next_obs[i * o..(i + 1) * o]);
            batch.action[r * a..(r + 1) * a].copy_from_slice(&self.action[i * a..(i + 1) * a]);
            batch.reward[r] = self.reward[i];
            batch.done[r] = self.terminated[i];
            batch.steps[r] = self.steps[i];
        }
        Ok(())
    }
}

/// Metadata keys of a saved replay.
const META_LEN: &str = "replay.len";
const META_NEXT: &str = "replay.next";
const META_CAPACITY: &str = "replay.capacity";
const META_INSERTED: &str = "replay.inserted";

impl Replay {
    /// The stored transitions as tensors — `replay.obs [len, obs_dim]`,
    /// `replay.action [len, act_dim]`, `replay.reward [len]`, `replay.next_obs`,
    /// `replay.terminated`, `replay.steps` (rows in storage order) — and the ring's counters as
    /// metadata, for [`crate::checkpoint::save`]. Borrows the storage: no copy.
    pub fn state(&self) -> (Vec<TensorRef<'_>>, BTreeMap<String, String>) {
        fn t<'a>(name: &str, shape: Vec<usize>, data: &'a [f32]) -> TensorRef<'a> {
            TensorRef { name: name.into(), shape, data }
        }
        let (n, o, a) = (self.len, self.obs_dim, self.act_dim);
        let tensors = vec![
            t("replay.obs", vec![n, o], &self.obs[..n * o]),
            t("replay.action", vec![n, a], &self.action[..n * a]),
            t("replay.reward", vec![n], &self.reward[..n]),
            t("replay.next_obs", vec![n, o], &self.next_obs[..n * o]),
            t("replay.terminated", vec![n], &self.terminated[..n]),
            t("replay.steps", vec![n], &self.steps[..n]),
        ];
        let meta = [
            (META_LEN, n as u64),
            (META_NEXT, self.next as u64),
            (META_CAPACITY, self.capacity as u64),
            (META_INSERTED, self.inserted),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect();
        (tensors, meta)
    }

    /// Pushes the transitions of a replay saved with [`Replay::state`] into this
    /// one, oldest first — so a smaller buffer keeps the newest — through the same
    /// checks as [`Replay::push`]: a file with the wrong dimensions, a non-finite
    /// number or a step count that is not a whole number >= 1 is rejected with an
    /// error naming it, before anything is pushed. A file without `replay.steps`
    /// (written before n-step returns) holds one-step transitions.
    /// Returns the number of transitions restored.
    pub fn restore(&mut self, ck: &Checkpoint) -> Result<usize, CheckpointError> {
        let (o, a) = (self.obs_dim, self.act_dim);
        let n = ck.meta_u64(META_LEN)? as usize;
        let next = ck.meta_u64(META_NEXT)? as usize;
        let saved_capacity = ck.meta_u64(META_CAPACITY)? as usize;
        let format = |msg: String| CheckpointError::Format { path: ck.path.clone(), msg };
        if n > saved_capacity || (n > 0 && next >= saved_capacity.max(1)) {
            return Err(format(format!(
                "replay counters len {n}, next {next}, capacity {saved_capacity} disagree"
            )));
        }
        let obs = ck.tensor("replay.obs", &[n, o])?;
        let action = ck.tensor("replay.action", &[n, a])?;
        let reward = ck.tensor("replay.reward", &[n])?;
        let next_obs = ck.tensor("replay.next_obs", &[n, o])?;
        let terminated = ck.tensor("replay.terminated", &[n])?;
        let ones = vec![1.0; n];
        let steps = optional_steps(ck, n, &ones)?;
        for (name, data) in [
            ("obs", obs),
            ("action", action),
            ("reward", reward),
            ("next_obs", next_obs),
            ("terminated", terminated),
        ] {
            if let Some(k) = data.iter().position(|v| !v.is_finite()) {
                return Err(format(format!("replay.{name} holds a non-finite value at flat index {k}")));
            }
        }
        if let Some(k) = steps.iter().position(|&v| !is_step_count(v)) {
            return Err(format(format!("replay.steps[{k}] = {} is not a whole number >= 1", steps[k])));
        }
        // A full ring's oldest row is `next`; a filling one's is row 0.
        let start = if n == saved_capacity { next } else { 0 };
        for k in 0..n {
            let i = (start + k) % n;
            self.push(Transition {
                obs: &obs[i * o..(i + 1) * o],
                action: &action[i * a..(i + 1) * a],
                reward: reward[i],
                next_obs: &next_obs[i * o..(i + 1) * o],
                terminated: terminated[i] != 0.0,
                steps: steps[i] as u32,
            })
            .map_err(|e| format(e.to_string()))?;
        }
        Ok(n)
    }
}

/// Whether a stored step count is one a transition can have (a whole number >= 1).
pub fn is_step_count(v: f32) -> bool {
    v >= 1.0 && v.fract() == 0.0 && v <= u32::MAX as f32
}

/// The `replay.steps` tensor of `n` rows, or `ones` when the file predates it.
pub fn optional_steps<'a>(
    ck: &'a Checkpoint,
    n: usize,
    ones: &'a [f32],
) -> Result<&'a [f32], CheckpointError> {
    if ck.tensors.contains_key("replay.steps") { ck.tensor("replay.steps", &[n]) } else { Ok(ones) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replay_bytes_is_what_new_allocates() {
        let r = Replay::new(10, 3, 2, 0).unwrap();
        let floats = r.obs.len()
            + r.next_obs.len()
            + r.action.len()
            + r.reward.len()
            + r.terminated.len()
            + r.steps.len();
        assert_eq!(replay_bytes(10, 3, 2), floats as u64 * 4);
        assert_eq!(replay_bytes(usize::MAX, 1000, 2), u64::MAX, "saturates");
    }

    /// Pushes row `k`: obs `[k, -k]`, action `k / 10`, reward `k`, next obs `[k + 1, -k - 1]`.
    fn push_row(r: &mut Replay, k: usize, terminated: bool, steps: u32) -> Result<(), ReplayError> {
        let v = k as f32;
        let (obs, action, next_obs) = ([v, -v], [v / 10.0], [v + 1.0, -v - 1.0]);
        r.push(Transition { obs: &obs, action: &action, reward: v, next_obs: &next_obs, terminated, steps })
    }

    #[test]
    fn ring_overwrites_oldest_and_samples_consistent_rows() {
        let mut r = Replay::new(3, 2, 1, 7).unwrap();
        for k in 0..5 {
            push_row(&mut r, k, k % 2 == 0, 1).unwrap();
        }
        assert_eq!(r.len(), 3);
        assert_eq!(r.inserted(), 5);
        let mut b = Batch::new(64, 2, 1);
        r.sample(&mut b).unwrap();
        let mut seen = [false; 5];
        for i in 0..64 {
            let k = b.reward[i];
            assert!(k >= 2.0, "oldest transitions were overwritten");
            seen[k as usize] = true;
            assert_eq!(b.obs[2 * i], k);
            assert_eq!(b.next_obs[2 * i + 1], -k - 1.0);
            assert_eq!(b.action[i], k / 10.0);
            assert_eq!(b.done[i], if (k as usize).is_multiple_of(2) { 1.0 } else { 0.0 });
        }
        assert!(seen[2] && seen[3] && seen[4]);
    }

    #[test]
    fn rejects_bad_transitions_and_empty_sampling() {
        let mut r = Replay::new(2, 2, 1, 0).unwrap();
        let mut b = Batch::new(1, 2, 1);
        assert_eq!(r.sample(&mut b), Err(ReplayError::Empty));
        let e = r.push(Transition {
            obs: &[0.0],
            action: &[0.0],
            reward: 0.0,
            next_obs: &[0.0, 0.0],
            terminated: false,
            steps: 1,
        });
        assert_eq!(e, Err(ReplayError::Dim { field: "obs", expected: 2, got: 1 }));
        let e = r.push(Transition {
            obs: &[0.0, 0.0],
            action: &[f32::NAN],
            reward: 0.0,
            next_obs: &[0.0, 0.0],
            terminated: false,
            steps: 1,
        });
        assert_eq!(e, Err(ReplayError::NonFinite { field: "action" }));
        assert_eq!(push_row(&mut r, 1, false, 0), Err(ReplayError::ZeroSteps(0)));
        assert!(r.is_empty());
        assert_eq!(Replay::new(0, 1, 1, 0).unwrap_err(), ReplayError::ZeroCapacity);
    }

    #[test]
    fn same_seed_same_samples() {
        let mk = || {
            let mut r = Replay::new(100, 2, 1, 42).unwrap();
            for k in 0..100 {
                push_row(&mut r, k, false, 1).unwrap();
            }
            let mut b = Batch::new(16, 2, 1);
            r.sample(&mut b).unwrap();
            b.reward
        };
        assert_eq!(mk(), mk());
    }

    #[test]
    fn prioritized_sampling_follows_td_errors_and_uniform_is_unchanged() {
        let fill = |r: &mut Replay| {
            for k in 0..8 {
                push_row(r, k, false, 1).unwrap();
            }
        };
        // alpha = 0 is the plain buffer, draw for draw.
        let mut plain = Replay::new(8, 2, 1, 5).unwrap();
        let mut off = Replay::new(8, 2, 1, 5).unwrap().with_priorities(PriorityConfig::default());
        assert!(!off.prioritized());
        fill(&mut plain);
        fill(&mut off);
        let (mut a, mut b) = (Batch::new(32, 2, 1), Batch::new(32, 2, 1));
        plain.sample(&mut a).unwrap();
        off.sample(&mut b).unwrap();
        assert_eq!(a.reward, b.reward);
        assert!(a.weights().is_none());
        // Before `start_update` the draws are the uniform ones, unweighted.
        let late = PriorityConfig { alpha: 0.6, start_update: 2, ..PriorityConfig::default() };
        let mut delayed = Replay::new(8, 2, 1, 5).unwrap().with_priorities(late);
        fill(&mut delayed);
        let mut c = Batch::new(32, 2, 1);
        delayed.sample(&mut c).unwrap();
        assert_eq!((c.reward.clone(), c.weights()), (a.reward.clone(), None));
        plain.sample(&mut a).unwrap();
        delayed.sample(&mut c).unwrap();
        assert_eq!((&c.reward, c.weights()), (&a.reward, None));
        delayed.sample(&mut c).unwrap();
        assert!(c.weights().is_some(), "the third draw is prioritized");
        // alpha = 1: after one update in which row 3 had |δ| 9 and every other row 1,
        // row 3 holds 9 / 16 of the mass, and its weight is the smallest.
        let cfg = PriorityConfig { alpha: 1.0, beta_start: 1.0, ..PriorityConfig::default() };
        let mut r = Replay::new(8, 2, 1, 5).unwrap().with_priorities(cfg);
        fill(&mut r);
        let mut all = Batch::new(8, 2, 1);
        all.slot.copy_from_slice(&[0, 1, 2, 3, 4, 5, 6, 7]);
        r.update_priorities(&all, &[1.0, 1.0, 1.0, 9.0, 1.0, 1.0, 1.0, 1.0]);
        let mut batch = Batch::new(64, 2, 1);
        let (mut hits, mut draws) = (0, 0);
        for _ in 0..100 {
            r.sample(&mut batch).unwrap();
            let w = batch.weights().expect("a prioritized draw is weighted");
            for (i, (&slot, &wi)) in batch.slot.iter().zip(w).enumerate() {
                assert_eq!(batch.reward[i] as usize, slot, "rows come from their slots");
                let want = if slot == 3 { 1.0 / 9.0 } else { 1.0 };
                assert!((wi - want).abs() < 1e-5, "row {i}: weight {wi}");
                hits += (slot == 3) as usize;
                draws += 1;
            }
        }
        let share = hits as f64 / draws as f64;
        assert!((share - 9.0 / 16.0).abs() < 0.03, "row 3 drawn {share}");
        // A new row gets the largest priority seen (9 + ε): it overwrites slot 0.
        push_row(&mut r, 8, false, 1).unwrap();
        r.sample(&mut batch).unwrap();
        let newest = batch.slot.iter().filter(|&&s| s == 0).count();
        assert!(newest > 10, "the new row is drawn at once ({newest} of 64)");
    }

    #[test]
    fn saved_replay_restores_oldest_first_and_rejects_bad_files() {
        let mut full = Replay::new(4, 2, 1, 7).unwrap();
        for k in 0..6 {
            push_row(&mut full, k, k % 3 == 0, 1 + (k % 3) as u32).unwrap();
        }
        let (tensors, meta) = full.state();
        let bytes = crate::checkpoint::to_safetensors(&tensors, &meta).unwrap();
        let ck = Checkpoint::from_bytes(&bytes, std::path::Path::new("replay.safetensors")).unwrap();
        // Into a buffer of 3: the newest three (rewards 3, 4, 5), oldest first.
        let mut small = Replay::new(3, 2, 1, 1).unwrap();
        assert_eq!(small.restore(&ck).unwrap(), 4);
        assert_eq!((small.len(), small.inserted()), (3, 4));
        assert_eq!(small.reward, vec![5.0, 3.0, 4.0], "ring slots after 4 pushes into 3");
        assert_eq!(small.terminated, vec![0.0, 1.0, 0.0]);
        assert_eq!(small.steps, vec![3.0, 1.0, 2.0], "the step counts travel with their rows");
        assert_eq!(&small.obs[4..6], &[4.0, -4.0]);
        // Into a large buffer: the four stored, in age order 2, 3, 4, 5.
        let mut big = Replay::new(10, 2, 1, 1).unwrap();
        big.restore(&ck).unwrap();
        assert_eq!(&big.reward[..4], &[2.0, 3.0, 4.0, 5.0]);
        // A buffer of other dimensions names the tensor and both shapes.
        let e = Replay::new(10, 3, 1, 1).unwrap().restore(&ck).unwrap_err().to_string();
        assert!(e.contains("replay.obs") && e.contains("[4, 3]") && e.contains("[4, 2]"), "{e}");
        // A file without `replay.steps` (older roam) holds one-step transitions; a
        // step count of 0 is refused.
        let no_steps: Vec<_> = tensors.iter().filter(|t| t.name != "replay.steps").cloned().collect();
        let old = Checkpoint::from_bytes(
            &crate::checkpoint::to_safetensors(&no_steps, &meta).unwrap(),
            std::path::Path::new("old.safetensors"),
        )
        .unwrap();
        let mut r = Replay::new(10, 2, 1, 1).unwrap();
        assert_eq!(r.restore(&old).unwrap(), 4);
        assert_eq!(&r.steps[..4], &[1.0; 4]);
        let zero = [0.0f32; 4];
        let mut bad: Vec<_> = no_steps.clone();
        bad.push(TensorRef { name: "replay.steps".into(), shape: vec![4], data: &zero });
        let ck0 = Checkpoint::from_bytes(
            &crate::checkpoint::to_safetensors(&bad, &meta).unwrap(),
            std::path::Path::new("zero.safetensors"),
        )
        .unwrap();
        let e = Replay::new(10, 2, 1, 1).unwrap().restore(&ck0).unwrap_err().to_string();
        assert!(e.contains("replay.steps[0] = 0") && e.contains("whole number >= 1"), "{e}");
        // A NaN is refused before anything is pushed.
        let mut obs = tensors[0].data.to_vec();
        obs[3] = f32::NAN;
        let mut bad = tensors.clone();
        bad[0].data = &obs;
        let ck = Checkpoint::from_bytes(
            &crate::checkpoint::to_safetensors(&bad, &meta).unwrap(),
            std::path::Path::new("bad.safetensors"),
        )
        .unwrap();
        let mut r = Replay::new(10, 2, 1, 1).unwrap();
        let e = r.restore(&ck).unwrap_err().to_string();
        assert!(e.contains("bad.safetensors") && e.contains("replay.obs") && e.contains("non-finite"), "{e}");
        assert_eq!(r.len(), 0);
    }
}
