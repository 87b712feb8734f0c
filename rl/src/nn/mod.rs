//! The MLP engine: dense layers with explicit forward/backward ([`mlp`]),
//! the Adam optimiser ([`adam`]), Polyak target averaging ([`polyak`]), losses ([`loss`]) and the
//! hidden layers' optional normalisation ([`layer_norm`]). All of it works on flat `f32` parameter vectors.

pub mod adam;
pub mod layer_norm;
pub mod loss;
pub mod mlp;
pub mod polyak;

pub use adam::{Adam, AdamConfig};
pub use mlp::{Activation, Mlp, NnError, Workspace, matmul_gflops};
pub use polyak::polyak_update;
