//! The environment interface shared by every simulator (Gymnasium semantics).
//!
//! Observations are written into caller-owned `f32` slices so that stepping an
//! environment never allocates; the batched `VecEnv` and the actor role rely on it.

/// A box (continuous) space: one closed interval per dimension.
#[derive(Debug, Clone, PartialEq)]
pub struct BoxSpace {
    pub low: Vec<f32>,
    pub high: Vec<f32>,
}

impl BoxSpace {
    /// A space of `dim` dimensions, each bounded by `[low, high]`.
    pub fn uniform(dim: usize, low: f32, high: f32) -> Self {
        Self { low: vec![low; dim], high: vec![high; dim] }
    }

    pub fn dim(&self) -> usize {
        self.low.len()
    }

    /// Whether `x` has this space's dimension and every entry lies in bounds.
    pub fn contains(&self, x: &[f32]) -> bool {
        x.len() == self.dim()
            && x.iter().zip(&self.low).zip(&self.high).all(|((v, lo), hi)| *v >= *lo && *v <= *hi)
    }
}

/// How an episode ended, or that it has not.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Outcome {
    /// The episode goes on.
    Running,
    /// The goal was reached (navigation) — a true terminal state.
    Success,
    /// The robot touched an obstacle — a true terminal state.
    Collision,
    /// The step budget ran out — truncation, the value still bootstraps.
    Timeout,
}

impl Outcome {
    pub fn as_str(self) -> &'static str {
        match self {
            Outcome::Running => "running",
            Outcome::Success => "success",
            Outcome::Collision => "collision",
            Outcome::Timeout => "timeout",
        }
    }
}

/// The result of one [`Env::step`], the observation excluded (it is written into
/// the caller's buffer).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    pub reward: f32,
    /// A true terminal state: the TD target must not bootstrap past it.
    pub terminated: bool,
    /// The episode was cut (time limit): the TD target still bootstraps.
    pub truncated: bool,
    /// Why the episode ended (`Running` while it goes on).
    pub outcome: Outcome,
}

impl Step {
    pub fn done(&self) -> bool {
        self.terminated || self.truncated
    }
}

/// An environment with Gymnasium semantics.
pub trait Env {
    fn observation_space(&self) -> &BoxSpace;
    fn action_space(&self) -> &BoxSpace;

    /// Starts a new episode. With `Some(seed)` the environment's random stream is
    /// reseeded, so the same seed gives a bit-identical episode; with `None` it
    /// continues its current stream. Writes the first observation into `obs`.
    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]);

    /// Applies `action` (clipped to the action space) for one control period and
    /// writes the next observation into `obs`.
    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Step;
}

/// Reseeds an environment's random stream when `reset` is given a seed (the
/// [`Env::reset`] contract); with `None` the stream continues.
#[inline]
pub(crate) fn reseed(rng: &mut rand_chacha::ChaCha8Rng, seed: Option<u64>) {
    if let Some(seed) = seed {
        *rng = rand::SeedableRng::seed_from_u64(seed);
    }
}

/// One entry of a normalised action as the dynamics read it: clipped to `[-1, 1]`,
/// NaN read as 0 (a NaN would poison the state for the rest of the episode).
#[inline]
pub(crate) fn unit_action(a: f32) -> f64 {
    if a.is_nan() { 0.0 } else { a.clamp(-1.0, 1.0) as f64 }
}
