//! `roam._roam.VecEnv`: the batched environment behind `roam.vector.RoamVectorEnv`
//! (the `gymnasium.vector.VectorEnv`), EnvPool style. Each `step` allocates one
//! numpy array per field (observations, rewards, terminated, truncated), hands
//! their memory to [`Batch::step`] with the GIL released, and returns them: the
//! caller owns them, nothing aliases them later. Episodes that ended in the step
//! are reported with their final observations, returns, lengths and outcomes.

use crate::args;
use crate::batch::{Batch, StepOut};
use crate::py_env::{bounds, dt, env_toml, value_error};
use crate::raster;
use crate::spec::Spec;
use numpy::prelude::*;
use numpy::{PyArray1, PyArray2, PyArray3, PyReadonlyArrayDyn};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::path::PathBuf;

#[pyclass(name = "VecEnv", module = "roam._roam")]
pub struct PyVecEnv {
    batch: Batch,
}

/// What the episodes that ended in a step leave behind: the final observations
/// (`N × obs_dim`; rows of envs still running hold their current observation),
/// the mask of envs that ended, and per env return, length and outcome.
type Ended<'py> = (
    Bound<'py, PyArray2<f32>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<i64>>,
    Vec<&'static str>,
);

type StepResult<'py> = (
    Bound<'py, PyArray2<f32>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<bool>>,
    Option<Ended<'py>>,
);

#[pymethods]
impl PyVecEnv {
    /// `num_envs` envs of `kind` (nav | tracking | pendulum), configured like
    /// `roam._roam.Env`, stepped on `num_threads` threads.
    #[new]
    #[pyo3(signature = (kind, num_envs, config=None, overrides=None, num_threads=1))]
    fn new(
        kind: &str,
        num_envs: usize,
        config: Option<PathBuf>,
        overrides: Option<&Bound<'_, PyDict>>,
        num_threads: usize,
    ) -> PyResult<Self> {
        let spec = Spec::resolve(args::kind(kind)?, config.as_deref(), &args::overrides(overrides)?)
            .map_err(value_error)?;
        Ok(PyVecEnv { batch: Batch::new(spec, num_envs, num_threads).map_err(value_error)? })
    }

    /// Resets every env (env `i` seeded with `seed + i`); the first observations.
    #[pyo3(signature = (seed=None))]
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<u64>) -> Bound<'py, PyArray2<f32>> {
        let (n, od) = (self.batch.num_envs(), self.batch.spec().obs_dim());
        let obs = PyArray2::<f32>::zeros(py, [n, od], false);
        // SAFETY: `obs` was just created here and is referenced nowhere else.
        let o = unsafe { obs.as_slice_mut() }.expect("a new array is contiguous");
        let batch = &mut self.batch;
        py.detach(|| batch.reset(seed, o));
        obs
    }

    /// Steps every env with its row of `actions` (`num_envs × act_dim`, finite):
    /// `(obs, rewards, terminated, truncated, ended)`, `ended` `None` when no
    /// episode ended, else [`Ended`]. Envs that ended are already reset.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArrayDyn<'py, f32>,
    ) -> PyResult<StepResult<'py>> {
        let (n, od, ad) = (self.batch.num_envs(), self.batch.spec().obs_dim(), self.batch.spec().act_dim());
        if actions.shape() != [n, ad] {
            return Err(value_error(format!(
                "actions: expected shape ({n}, {ad}), got {:?}",
                actions.shape()
            )));
        }
        let a = actions.as_slice().map_err(|e| value_error(format!("actions: {e}")))?;
        // SAFETY (each `as_slice_mut` below): the arrays were just created here, are
        // contiguous and referenced nowhere else until they are returned.
        let obs = unsafe { PyArray2::<f32>::new(py, [n, od], false) };
        let rewards = unsafe { PyArray1::<f64>::new(py, [n], false) };
        let terminated = unsafe { PyArray1::<bool>::new(py, [n], false) };
        let truncated = unsafe { PyArray1::<bool>::new(py, [n], false) };
        let out = unsafe {
            StepOut {
                obs: obs.as_slice_mut().expect("contiguous"),
                rewards: rewards.as_slice_mut().expect("contiguous"),
                terminated: terminated.as_slice_mut().expect("contiguous"),
                truncated: truncated.as_slice_mut().expect("contiguous"),
            }
        };
        let batch = &mut self.batch;
        let ended = py.detach(|| batch.step(a, out)).map_err(value_error)?;
        let ended = if ended == 0 { None } else { Some(self.ended(py)) };
        Ok((obs, rewards, terminated, truncated, ended))
    }

    /// Env `i`'s current state as an `H × W × 3` uint8 picture.
    fn render_rgb<'py>(&self, py: Python<'py>, i: usize) -> PyResult<Bound<'py, PyArray3<u8>>> {
        if i >= self.batch.num_envs() {
            return Err(value_error(format!("env index {i}; allowed: 0 ..= {}", self.batch.num_envs() - 1)));
        }
        let c = raster::render(self.batch.env(i));
        PyArray1::from_vec(py, c.rgb).reshape([c.height, c.width, 3])
    }

    fn observation_bounds<'py>(
        &self,
        py: Python<'py>,
    ) -> (Bound<'py, PyArray1<f32>>, Bound<'py, PyArray1<f32>>) {
        bounds(py, &self.batch.spec().obs_space)
    }

    fn action_bounds<'py>(&self, py: Python<'py>) -> (Bound<'py, PyArray1<f32>>, Bound<'py, PyArray1<f32>>) {
        bounds(py, &self.batch.spec().act_space)
    }

    fn env_config_toml(&self) -> PyResult<String> {
        env_toml(self.batch.spec())
    }

    #[getter]
    fn num_envs(&self) -> usize {
        self.batch.num_envs()
    }

    #[getter]
    fn dt(&self) -> f64 {
        dt(self.batch.spec())
    }
}

impl PyVecEnv {
    /// The [`Ended`] record of the last step.
    fn ended<'py>(&self, py: Python<'py>) -> Ended<'py> {
        let (n, od) = (self.batch.num_envs(), self.batch.spec().obs_dim());
        let fin = PyArray2::<f32>::zeros(py, [n, od], false);
        // SAFETY: `fin` was just created here and is referenced nowhere else.
        self.batch.final_obs(unsafe { fin.as_slice_mut() }.expect("contiguous"));
        let (mut mask, mut ret, mut len, mut outcome) =
            (vec![false; n], vec![0.0; n], vec![0i64; n], vec![""; n]);
        for i in 0..n {
            if let Some((r, l, o)) = self.batch.finished(i) {
                (mask[i], ret[i], len[i], outcome[i]) = (true, r, l as i64, o.as_str());
            }
        }
        (fin, PyArray1::from_vec(py, mask), PyArray1::from_vec(py, ret), PyArray1::from_vec(py, len), outcome)
    }
}
