//! Rewrites `docs/scenes/scene{1,2,3,4}.svg` from the built-in scenes:
//! `cargo run -p roam-sim --example render_scenes`.

use std::path::PathBuf;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../docs/scenes");
    std::fs::create_dir_all(&dir)?;
    for n in 1..=4 {
        let path = dir.join(format!("scene{n}.svg"));
        std::fs::write(&path, roam_sim::nav::picture::scene_picture(n)?)?;
        println!("wrote {}", path.display());
    }
    Ok(())
}
