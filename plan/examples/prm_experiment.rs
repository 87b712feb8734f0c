//! Runs the PRM comparison of docs/paper.md §8 on Scene 2 with the hand-written
//! go-to-goal policy and the analytic clearance critic, prints the table, and
//! writes `docs/plots/prm_scene2.svg` (see `experiment::scene2_picture`).
//!
//! `cargo run --release -p roam-plan --example prm_experiment [-- <svg path>]`

use roam_plan::experiment::scene2_picture;

fn main() -> anyhow::Result<()> {
    let out = std::env::args().nth(1).unwrap_or_else(|| "docs/plots/prm_scene2.svg".into());
    let (c, svg) = scene2_picture()?;
    println!(
        "| strategy | directed edges | pairs checked | paths found | mean length (m) | hops | hop success | goals reached |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for r in [&c.value_linkage, &c.straight_line] {
        println!(
            "| {} | {} | {} | {}/{} | {:.2} | {} | {:.1}% | {}/{} |",
            r.strategy,
            r.edges,
            r.pairs_checked,
            r.paths_found,
            r.queries,
            r.mean_path_length,
            r.hops,
            100.0 * r.hop_success_rate(),
            r.goals_reached,
            r.queries
        );
    }
    std::fs::write(&out, svg)?;
    println!("wrote {out}");
    Ok(())
}
