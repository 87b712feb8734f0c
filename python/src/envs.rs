//! [`AnyEnv`]: the three simulators of `roam-sim` behind one concrete type, so a
//! batch of them is a plain `roam_sim::VecEnv<AnyEnv>` (the same auto-reset code the
//! actor role runs) and the Python classes hold no trait objects.

use roam_sim::tracking::TrackingEnv;
use roam_sim::{BoxSpace, Env, NavEnv, Pendulum, Step};

/// One environment of any kind roam simulates.
pub enum AnyEnv {
    Nav(Box<NavEnv>),
    Tracking(Box<TrackingEnv>),
    Pendulum(Box<Pendulum>),
}

impl AnyEnv {
    /// The wrapped env as a trait object (every call below dispatches through it once).
    fn inner(&self) -> &dyn Env {
        match self {
            AnyEnv::Nav(e) => e.as_ref(),
            AnyEnv::Tracking(e) => e.as_ref(),
            AnyEnv::Pendulum(e) => e.as_ref(),
        }
    }
}

impl Env for AnyEnv {
    fn observation_space(&self) -> &BoxSpace {
        self.inner().observation_space()
    }

    fn action_space(&self) -> &BoxSpace {
        self.inner().action_space()
    }

    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) {
        match self {
            AnyEnv::Nav(e) => e.reset(seed, obs),
            AnyEnv::Tracking(e) => e.reset(seed, obs),
            AnyEnv::Pendulum(e) => e.reset(seed, obs),
        }
    }

    #[inline]
    fn step(&mut self, action: &[f32], obs: &mut [f32]) -> Step {
        match self {
            AnyEnv::Nav(e) => e.step(action, obs),
            AnyEnv::Tracking(e) => e.step(action, obs),
            AnyEnv::Pendulum(e) => e.step(action, obs),
        }
    }
}
