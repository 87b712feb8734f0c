//! The pictures of the built-in scenes kept in `docs/scenes/`: a [`NavEnv`] reset
//! with seed 0, drawn by its SVG renderer ([`super::render`]).
//!
//! Its own module (not part of `render`) because it builds an environment: the
//! renderer draws a world and knows nothing of [`NavEnv`], which uses it.

use super::nav_env::{NavConfig, NavEnv};
use super::world::World;
use crate::env::Env;
use crate::error::SimError;

/// The picture of built-in scene `n` kept in `docs/scenes/scene{n}.svg`: the
/// world with the first episode of seed 0 (start, goal and a 60-beam scan).
/// `cargo run -p roam-sim --example render_scenes` rewrites the files; a test
/// checks they are current.
pub fn scene_picture(n: u32) -> Result<String, SimError> {
    let env_cfg = NavConfig { scene: n, ..Default::default() };
    let mut env = NavEnv::new(env_cfg)?;
    let mut obs = vec![0.0f32; env.observation_space().dim()];
    env.reset(Some(0), &mut obs);
    let title = format!("{}: {}; seed 0, 60 beams", env.scene_name(), scene_summary(env.world()));
    Ok(env.render_svg(Some(&title), &[]))
}

fn scene_summary(w: &World) -> String {
    let (lo, hi) = w.extent();
    format!(
        "{:.0}x{:.0} m, {} fixed + {} moving",
        hi.x - lo.x,
        hi.y - lo.y,
        w.static_shapes().len(),
        w.moving().len()
    )
}
