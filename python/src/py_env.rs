//! `roam._roam.Env`: one environment for `roam.env.RoamEnv` (the `gymnasium.Env`).
//! Holds the resolved [`Spec`] and one [`AnyEnv`]; every observation it returns is
//! reduced by the spec's laser pooling and is a fresh numpy array.

use crate::args;
use crate::batch::check_actions;
use crate::env_section::EnvKind;
use crate::envs::AnyEnv;
use crate::raster;
use crate::spec::Spec;
use numpy::prelude::*;
use numpy::{PyArray1, PyArray3, PyReadonlyArrayDyn};
use pyo3::exceptions::{PyNotImplementedError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use roam_sim::Env;
use roam_sim::nav::Vec2;
use std::path::PathBuf;

/// What `step` hands Python: `(obs, reward, terminated, truncated, outcome)`.
type StepResult<'py> = (Bound<'py, PyArray1<f32>>, f64, bool, bool, &'static str);

#[pyclass(name = "Env", module = "roam._roam")]
pub struct PyEnv {
    spec: Spec,
    env: AnyEnv,
    raw: Vec<f32>,
    /// The robot's positions this episode (navigation), for the SVG picture.
    trail: Vec<Vec2>,
}

impl PyEnv {
    fn obs<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        let mut out = vec![0.0; self.spec.obs_dim()];
        self.spec.reduce(&self.raw, &mut out);
        PyArray1::from_vec(py, out)
    }

    fn record(&mut self) {
        if let AnyEnv::Nav(e) = &self.env {
            let s = e.robot_state();
            self.trail.push(Vec2::new(s.x, s.y));
        }
    }
}

/// A `ValueError` carrying roam's message.
pub fn value_error(e: String) -> PyErr {
    PyValueError::new_err(e)
}

#[pymethods]
impl PyEnv {
    /// `kind`: nav | tracking | pendulum; `config`: a TOML file of roam's
    /// configuration; `overrides`: `{key: value}`, each a `--set` of the env section.
    #[new]
    #[pyo3(signature = (kind, config=None, overrides=None))]
    fn new(kind: &str, config: Option<PathBuf>, overrides: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let spec = Spec::resolve(args::kind(kind)?, config.as_deref(), &args::overrides(overrides)?)
            .map_err(value_error)?;
        let env = spec.build(1).map_err(value_error)?.pop().expect("one env built");
        let raw = vec![0.0; spec.raw_obs_dim()];
        Ok(PyEnv { spec, env, raw, trail: Vec::new() })
    }

    /// Starts an episode (`seed`: reseeds the env's stream; `None` continues it).
    #[pyo3(signature = (seed=None))]
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<u64>) -> Bound<'py, PyArray1<f32>> {
        self.env.reset(seed, &mut self.raw);
        self.trail.clear();
        self.record();
        self.obs(py)
    }

    /// One step: `(obs, reward, terminated, truncated, outcome)`; the action must
    /// have the action space's shape and be finite.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: PyReadonlyArrayDyn<'py, f32>,
    ) -> PyResult<StepResult<'py>> {
        let ad = self.spec.act_dim();
        if action.shape() != [ad] {
            return Err(value_error(format!("action: expected shape ({ad},), got {:?}", action.shape())));
        }
        let a = action.as_slice().map_err(|e| value_error(format!("action: {e}")))?;
        check_actions(a, 1, ad).map_err(|e| value_error(e.replace("actions[0, ", "action[")))?;
        let st = self.env.step(a, &mut self.raw);
        self.record();
        Ok((self.obs(py), st.reward as f64, st.terminated, st.truncated, st.outcome.as_str()))
    }

    /// The current state as an `H × W × 3` uint8 picture.
    fn render_rgb<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray3<u8>>> {
        let c = raster::render(&self.env);
        numpy::PyArray1::from_vec(py, c.rgb).reshape([c.height, c.width, 3])
    }

    /// The current state as an SVG document (navigation: world, robot, goal,
    /// lidar rays and this episode's path; `roam_sim::nav::render`).
    #[pyo3(signature = (title=None))]
    fn render_svg(&self, title: Option<&str>) -> PyResult<String> {
        match &self.env {
            AnyEnv::Nav(e) => Ok(e.render_svg(title, &self.trail)),
            _ => Err(PyNotImplementedError::new_err(
                "render_svg: SVG pictures exist for the navigation env only",
            )),
        }
    }

    /// `(low, high)` of the (reduced) observation space.
    fn observation_bounds<'py>(
        &self,
        py: Python<'py>,
    ) -> (Bound<'py, PyArray1<f32>>, Bound<'py, PyArray1<f32>>) {
        bounds(py, &self.spec.obs_space)
    }

    /// `(low, high)` of the action space.
    fn action_bounds<'py>(&self, py: Python<'py>) -> (Bound<'py, PyArray1<f32>>, Bound<'py, PyArray1<f32>>) {
        bounds(py, &self.spec.act_space)
    }

    /// The resolved configuration's `[env]` section as TOML (every key and value used).
    fn env_config_toml(&self) -> PyResult<String> {
        env_toml(&self.spec)
    }

    /// The world's name (navigation: the scene or map; else the env kind).
    #[getter]
    fn world_name(&self) -> String {
        match &self.env {
            AnyEnv::Nav(e) => e.scene_name().to_string(),
            _ => self.spec.kind.as_str().to_string(),
        }
    }

    /// Seconds per step (the control period), for `render_fps`.
    #[getter]
    fn dt(&self) -> f64 {
        dt(&self.spec)
    }
}

/// A space's `(low, high)` as numpy arrays.
pub fn bounds<'py>(
    py: Python<'py>,
    s: &roam_sim::BoxSpace,
) -> (Bound<'py, PyArray1<f32>>, Bound<'py, PyArray1<f32>>) {
    (PyArray1::from_slice(py, &s.low), PyArray1::from_slice(py, &s.high))
}

/// The `[env]` section of the spec's configuration as TOML.
pub fn env_toml(spec: &Spec) -> PyResult<String> {
    toml::to_string(&spec.config).map_err(|e| value_error(format!("[env] as TOML: {e}")))
}

/// The control period of the spec's env (s).
pub fn dt(spec: &Spec) -> f64 {
    match spec.kind {
        EnvKind::Nav => spec.config.nav.dt,
        EnvKind::Tracking => spec.config.tracking.control_period,
        EnvKind::Pendulum => roam_sim::PendulumConfig::default().dt,
    }
}
