//! Runs the PRM comparison of PAPER.md §4 on Scene 2 with the hand-written
//! go-to-goal policy and the analytic clearance critic, prints the table, and
//! writes `docs/plots/prm_scene2.svg` (value-linkage roadmap, straight-line
//! roadmap dashed underneath, the first found path and its driven trajectory).
//!
//! `cargo run --release -p roam-plan --example prm_experiment [-- <svg path>]`

use roam_plan::experiment::{PrmExperimentConfig, compare_prm, queries};
use roam_plan::navigator::{Navigator, NavigatorConfig};
use roam_plan::policy::{ClearanceCritic, GoToGoal};
use roam_plan::prm::ValueLinkage;
use roam_plan::render::{RoadmapPicture, roadmap_svg};
use roam_sim::nav::{NavConfig, NavEnv, Scene, Vec2};

fn main() -> anyhow::Result<()> {
    let out = std::env::args().nth(1).unwrap_or_else(|| "docs/plots/prm_scene2.svg".into());
    let env = NavEnv::with_scene(NavConfig::default(), Scene::builtin(2)?)?;
    let mut critic = ClearanceCritic::for_env(&env);
    let mut policy = GoToGoal::default();
    let cfg = PrmExperimentConfig::default();
    let c = compare_prm(&env, &mut policy, &mut critic, &cfg)?;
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
    // The picture: the first query the value-linkage roadmap answers.
    let mut map = c.value_map.clone();
    let mut vl = ValueLinkage::new(env.clone(), &mut policy, &mut critic, cfg.linkage.clone())?;
    let mut path = Vec::new();
    let mut start = None;
    for (s, g) in queries(&env, cfg.queries, cfg.query_seed) {
        if let Some(p) = map.query(Vec2::new(s.x, s.y), g, &mut vl)? {
            path = p.waypoints;
            start = Some(s);
            break;
        }
    }
    drop(vl);
    let mut traj = Vec::new();
    if let Some(s) = start {
        let mut nav = Navigator::new(&mut policy, NavigatorConfig::default());
        traj = nav.follow(&mut env.clone(), s, &path).trajectory;
    }
    let edges = c.value_map.undirected_edges();
    let other = c.straight_map.undirected_edges();
    let title = format!(
        "Scene 2 PRM, {} points, k = {}: value linkage (solid, {} links) vs straight line (dashed, {} links)",
        c.value_map.nodes().len(),
        cfg.prm.k,
        edges.len(),
        other.len()
    );
    let svg = roadmap_svg(
        env.world(),
        &RoadmapPicture {
            title: Some(&title),
            nodes: c.value_map.nodes(),
            edges: &edges,
            other_edges: &other,
            path: &path,
            trajectory: &traj,
            robot_radius: env.config().robot_radius,
        },
    );
    std::fs::write(&out, svg)?;
    println!("wrote {out}");
    Ok(())
}
