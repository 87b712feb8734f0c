//! `roam._roam.VecEnv`: the batched environment behind `roam.vector.RoamVectorEnv`
//! (the `gymnasium.vector.VectorEnv`), EnvPool style. Each `step` copies the
//! actions into a reused buffer, allocates one numpy array per field
//! (observations, rewards, terminated, truncated), hands their memory to
//! [`Batch::step`] with the GIL released, and returns them with the step's info
//! dict: the caller owns them, nothing aliases them later. The info of episodes
//! that ended in the step (final observations, returns, lengths, outcomes, in
//! Gymnasium's masked layout) is built here, natively, so the Python wrapper does
//! no work per env.

use crate::args;
use crate::batch::{Batch, StepOut};
use crate::py_env::{bounds, dt, env_toml, value_error};
use crate::raster;
use crate::spec::Spec;
use numpy::prelude::*;
use numpy::{PyArray1, PyArray2, PyArray3, PyArrayDyn, PyUntypedArrayMethods};
use pyo3::exceptions::PyTypeError;
use pyo3::intern;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyInt, PyString};
use std::path::PathBuf;

#[pyclass(name = "VecEnv", module = "roam._roam")]
pub struct PyVecEnv {
    batch: Batch,
    /// The last step's actions (`N × act_dim`), copied out of the caller's array
    /// before the GIL is released, so Python cannot change them mid-step.
    actions: Vec<f32>,
    /// Scratch for the final observations of the envs whose episode ended.
    final_obs: Vec<f32>,
}

type StepResult<'py> = (
    Bound<'py, PyArray2<f32>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyDict>,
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
        let batch = Batch::new(spec, num_envs, num_threads).map_err(value_error)?;
        Ok(PyVecEnv { batch, actions: Vec::new(), final_obs: Vec::new() })
    }

    /// Resets every env; the first observations. `seed`: `None` (every stream
    /// continues), an int (env `i` gets `seed + i`), or a sequence of `num_envs`
    /// ints or Nones (env `i` gets `seed[i]`, Gymnasium's convention).
    #[pyo3(signature = (seed=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: Option<&Bound<'py, PyAny>>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let seeds = seed.map(|s| Seeds::extract(s, self.batch.num_envs())).transpose()?;
        let (n, od) = (self.batch.num_envs(), self.batch.spec().obs_dim());
        let obs = PyArray2::<f32>::zeros(py, [n, od], false);
        // SAFETY: `obs` was just created here and is referenced nowhere else.
        let o = unsafe { obs.as_slice_mut() }.expect("a new array is contiguous");
        let batch = &mut self.batch;
        match seeds {
            None => py.detach(|| batch.reset(None, o)),
            Some(Seeds::Base(s)) => py.detach(|| batch.reset(Some(s), o)),
            Some(Seeds::Each(v)) => py.detach(|| batch.reset_each(&v, o)).map_err(value_error)?,
        }
        Ok(obs)
    }

    /// Steps every env with its row of `actions` (`num_envs × act_dim`, finite;
    /// anything numpy turns into such an array): `(obs, rewards, terminated,
    /// truncated, info)`, `info` empty when no episode ended, else the ended
    /// episodes' record (see [`PyVecEnv::ended_info`]). Envs that ended are
    /// already reset.
    fn step<'py>(&mut self, py: Python<'py>, actions: &Bound<'py, PyAny>) -> PyResult<StepResult<'py>> {
        let (n, od) = (self.batch.num_envs(), self.batch.spec().obs_dim());
        self.take_actions(py, actions)?;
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
        let (batch, a) = (&mut self.batch, &self.actions);
        let ended = py.detach(|| batch.step(a, out)).map_err(value_error)?;
        let info = if ended == 0 { PyDict::new(py) } else { self.ended_info(py)? };
        Ok((obs, rewards, terminated, truncated, info))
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
    /// Copies `actions` (checked: shape `(num_envs, act_dim)`) into the action
    /// buffer. A C-contiguous float32 array is read directly; anything else goes
    /// through `numpy.ascontiguousarray(actions, float32)` first.
    fn take_actions<'py>(&mut self, py: Python<'py>, actions: &Bound<'py, PyAny>) -> PyResult<()> {
        let (n, ad) = (self.batch.num_envs(), self.batch.spec().act_dim());
        let array = match actions.cast::<PyArrayDyn<f32>>() {
            Ok(a) if a.is_c_contiguous() => a.clone(),
            _ => {
                let numpy = py.import(intern!(py, "numpy"))?;
                let a = numpy
                    .call_method1(intern!(py, "ascontiguousarray"), (actions, intern!(py, "float32")))?;
                a.cast_into::<PyArrayDyn<f32>>().map_err(|e| value_error(format!("actions: {e}")))?
            }
        };
        if array.shape() != [n, ad] {
            return Err(value_error(format!("actions: expected shape ({n}, {ad}), got {:?}", array.shape())));
        }
        // SAFETY: the array is contiguous and read while the GIL is held, so no
        // Python code runs (and writes it) during the copy.
        let a = unsafe { array.as_slice() }.map_err(|e| value_error(format!("actions: {e}")))?;
        self.actions.clear();
        self.actions.extend_from_slice(a);
        Ok(())
    }

    /// The info dict of a step in which some episodes ended, Gymnasium's layout
    /// (`_key` masks say which envs an entry is for): `final_obs` (object array:
    /// the observation each ended episode ended in, else None), `final_info`
    /// (`outcome`: success | collision | timeout), and `episode` (`r` return,
    /// `l` length, as RecordEpisodeStatistics reports them).
    fn ended_info<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let (n, od) = (self.batch.num_envs(), self.batch.spec().obs_dim());
        self.final_obs.resize(n * od, 0.0);
        self.batch.final_obs(&mut self.final_obs);
        let (mut mask, mut ret, mut len) = (vec![false; n], vec![0.0; n], vec![0i64; n]);
        let mut fin: Vec<Py<PyAny>> = Vec::with_capacity(n);
        let mut outcome: Vec<Py<PyAny>> = Vec::with_capacity(n);
        for i in 0..n {
            match self.batch.finished(i) {
                Some((r, l, o)) => {
                    (mask[i], ret[i], len[i]) = (true, r, l as i64);
                    fin.push(
                        PyArray1::from_slice(py, &self.final_obs[i * od..(i + 1) * od]).into_any().unbind(),
                    );
                    outcome.push(PyString::intern(py, o.as_str()).into_any().unbind());
                }
                None => {
                    fin.push(py.None());
                    outcome.push(py.None());
                }
            }
        }
        let mask = PyArray1::from_vec(py, mask);
        let final_info = PyDict::new(py);
        final_info.set_item(intern!(py, "outcome"), PyArray1::from_vec(py, outcome))?;
        final_info.set_item(intern!(py, "_outcome"), &mask)?;
        let episode = PyDict::new(py);
        episode.set_item(intern!(py, "r"), PyArray1::from_vec(py, ret))?;
        episode.set_item(intern!(py, "l"), PyArray1::from_vec(py, len))?;
        episode.set_item(intern!(py, "_r"), &mask)?;
        episode.set_item(intern!(py, "_l"), &mask)?;
        let info = PyDict::new(py);
        info.set_item(intern!(py, "final_obs"), PyArray1::from_vec(py, fin))?;
        info.set_item(intern!(py, "_final_obs"), &mask)?;
        info.set_item(intern!(py, "final_info"), final_info)?;
        info.set_item(intern!(py, "_final_info"), &mask)?;
        info.set_item(intern!(py, "episode"), episode)?;
        info.set_item(intern!(py, "_episode"), &mask)?;
        Ok(info)
    }
}

/// The `seed` argument of `reset`, checked.
enum Seeds {
    /// One int: env `i` gets `seed + i`.
    Base(u64),
    /// One int or None per env.
    Each(Vec<Option<u64>>),
}

impl Seeds {
    fn extract(seed: &Bound<'_, PyAny>, n: usize) -> PyResult<Seeds> {
        let one = |v: &Bound<'_, PyAny>, what: &str| -> PyResult<u64> {
            v.extract::<u64>()
                .map_err(|_| value_error(format!("{what} = {v}: a seed is an int in 0 ..= 2**64 - 1")))
        };
        let type_error = || {
            PyTypeError::new_err(format!(
                "seed = {seed}: RoamVectorEnv.reset takes None, one int (env i gets seed + i) or a list of \
                 num_envs = {n} ints or Nones"
            ))
        };
        if seed.is_instance_of::<PyString>() {
            return Err(type_error());
        }
        if seed.is_instance_of::<PyInt>() {
            return one(seed, "seed").map(Seeds::Base);
        }
        let Ok(items) = seed.try_iter() else {
            // Not a sequence: a numpy integer, or something that is no seed.
            return seed.extract::<u64>().map(Seeds::Base).map_err(|_| type_error());
        };
        let mut seeds = Vec::with_capacity(n);
        for (i, item) in items.enumerate() {
            let item = item?;
            seeds.push(if item.is_none() { None } else { Some(one(&item, &format!("seed[{i}]"))?) });
        }
        Ok(Seeds::Each(seeds))
    }
}
