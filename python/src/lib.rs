//! roam for Python: the native module `roam._roam` of the `roam` package in this
//! folder (built with maturin, see `pyproject.toml`). The Python half (`roam/`)
//! wraps these classes as Gymnasium environments and registers their ids.
//!
//! * [`env_section`]: `[env]` of roam's configuration (defaults, validation, errors);
//! * [`spec`]: keywords → a resolved env: spaces, reduction, builders;
//! * [`envs`]: the three simulators behind one type;
//! * [`batch`]: N envs in `roam_sim::VecEnv` shards, stepped into caller buffers;
//! * [`raster`]: RGB pictures; [`args`]: Python values → TOML values;
//! * [`py_env`], [`py_vec`]: the Python classes `Env` and `VecEnv`.

pub mod args;
pub mod batch;
pub mod env_section;
pub mod envs;
pub mod py_env;
pub mod py_vec;
pub mod raster;
pub mod spec;

use pyo3::prelude::*;

/// Native half of the `roam` package: `Env`, `VecEnv`, the scene list and the
/// embedded default configuration.
#[pymodule(name = "_roam")]
mod roam_native {
    use pyo3::prelude::*;

    #[pymodule_export]
    use crate::py_env::PyEnv;
    #[pymodule_export]
    use crate::py_vec::PyVecEnv;

    /// The built-in navigation scenes (`env.scene`), the files of `sim/scenes/`.
    #[pyfunction]
    fn scenes() -> Vec<u32> {
        (1..).take_while(|n| roam_sim::Scene::builtin_source(*n).is_some()).collect()
    }

    /// roam's embedded default configuration (`config/default.toml`): every key a
    /// keyword may set, with its documentation.
    #[pyfunction]
    fn default_config() -> &'static str {
        crate::env_section::DEFAULT_TOML
    }

    #[pymodule_init]
    fn init(m: &Bound<'_, PyModule>) -> PyResult<()> {
        m.add("__version__", env!("CARGO_PKG_VERSION"))
    }
}
