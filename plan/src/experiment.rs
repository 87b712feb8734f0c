//! The PRM experiment of docs/paper.md §8: the same scene, sampled points and queries,
//! with edges judged by value linkage (eq. 27) and by straight-line collision
//! checking; each found path is then driven hop by hop with the local policy.
//! Pure: returns the numbers (and the roadmaps for pictures); printing and files
//! are the caller's business (`examples/prm_experiment.rs`).
//!
//! Queries are the start/goal pairs of `NavEnv::reset(Some(seed))` for
//! `seed = query_seed, query_seed + 1, …` (free, with the env's clearance and
//! distance bounds, random start heading), so both strategies answer the same
//! queries.

use crate::error::PlanError;
use crate::navigator::{Navigator, NavigatorConfig};
use crate::policy::{ActionValue, ClearanceCritic, GoToGoal, LocalPolicy};
use crate::prm::{EdgeValidity, PrmConfig, Roadmap, StraightLineCheck, ValueLinkage, ValueLinkageConfig};
use crate::render::{RoadmapPicture, roadmap_svg};
use roam_sim::nav::{NavEnv, RobotState, Vec2};
use roam_sim::{Env, Outcome};
use std::time::Instant;

/// Experiment parameters: a TOML document with `[prm]`, `[linkage]`,
/// `[navigator]` tables and the scalar keys below ([`PrmExperimentConfig::from_toml_str`]).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PrmExperimentConfig {
    pub prm: PrmConfig,
    pub linkage: ValueLinkageConfig,
    /// Extra margin of the straight-line check beyond the robot radius (m). Default: `0.05`.
    pub straight_line_margin: f64,
    pub navigator: NavigatorConfig,
    /// Start/goal queries. Default: `20`.
    pub queries: usize,
    /// Seed of the first query. Default: `1000`.
    pub query_seed: u64,
}

impl Default for PrmExperimentConfig {
    fn default() -> Self {
        Self {
            prm: PrmConfig::default(),
            linkage: ValueLinkageConfig::default(),
            straight_line_margin: 0.05,
            navigator: NavigatorConfig { record_trajectory: false, ..Default::default() },
            queries: 20,
            query_seed: 1000,
        }
    }
}

impl PrmExperimentConfig {
    /// Parses and validates a TOML document; errors name the key and value.
    pub fn from_toml_str(text: &str) -> Result<Self, PlanError> {
        let cfg: PrmExperimentConfig = toml::from_str(text).map_err(|e| {
            PlanError::config("prm experiment config", e.message(), "see PrmExperimentConfig")
        })?;
        cfg.prm.validate()?;
        if !(cfg.straight_line_margin.is_finite() && cfg.straight_line_margin >= 0.0) {
            return Err(PlanError::config("straight_line_margin", cfg.straight_line_margin, "[0, ∞)"));
        }
        if cfg.navigator.hop_max_steps == 0 {
            return Err(PlanError::config("navigator.hop_max_steps", 0, "≥ 1"));
        }
        Ok(cfg)
    }
}

/// Results of one strategy (serialised into the PRM experiment's report).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct StrategyResult {
    pub strategy: &'static str,
    /// Directed edges of the roadmap (a straight-line link counts twice).
    pub edges: usize,
    /// Directed pairs judged while building.
    pub pairs_checked: usize,
    pub queries: usize,
    pub paths_found: usize,
    /// Mean length of the found paths (m); 0 when none.
    pub mean_path_length: f64,
    pub hops: usize,
    pub hop_successes: usize,
    /// Queries whose every hop succeeded.
    pub goals_reached: usize,
    /// Planning time: building the roadmap (every pair judged), in seconds.
    pub build_seconds: f64,
    /// Planning time: answering every query (inserting start and goal, linking them
    /// with the same strategy, the shortest-path search), in seconds. Driving is not
    /// included.
    pub query_seconds: f64,
}

impl StrategyResult {
    pub fn hop_success_rate(&self) -> f64 {
        if self.hops == 0 { 0.0 } else { self.hop_successes as f64 / self.hops as f64 }
    }
}

/// Both strategies side by side, and the roadmaps (for pictures).
#[derive(Debug, Clone)]
pub struct PrmComparison {
    pub value_linkage: StrategyResult,
    pub straight_line: StrategyResult,
    pub value_map: Roadmap,
    pub straight_map: Roadmap,
}

/// The start/goal queries of the experiment.
pub fn queries(env: &NavEnv, n: usize, first_seed: u64) -> Vec<(RobotState, Vec2)> {
    let mut env = env.clone();
    let mut obs = vec![0.0; env.config().obs_dim()];
    (0..n as u64)
        .map(|i| {
            env.reset(Some(first_seed + i), &mut obs);
            (env.robot_state(), env.goal())
        })
        .collect()
}

/// Runs the comparison on `env`'s scene with `policy` (hops, and `π` of eq. 27)
/// and `critic` (`Q` of eq. 27).
pub fn compare_prm<P: LocalPolicy, C: ActionValue>(
    env: &NavEnv,
    policy: &mut P,
    critic: &mut C,
    cfg: &PrmExperimentConfig,
) -> Result<PrmComparison, PlanError> {
    let world = env.world().clone();
    let qs = queries(env, cfg.queries, cfg.query_seed);
    let prm = PrmConfig { robot_radius: env.config().robot_radius, ..cfg.prm.clone() };

    let secs = |t: Instant| t.elapsed().as_secs_f64();
    let mut vl = ValueLinkage::new(env.clone(), &mut *policy, &mut *critic, cfg.linkage.clone())?;
    let t = Instant::now();
    let mut value_map = Roadmap::build(&world, &prm, &mut vl)?;
    let value_build = secs(t);
    let t = Instant::now();
    let value_paths = answer(&mut value_map, &qs, &mut vl)?;
    let value_query = secs(t);
    drop(vl);

    let mut sl = StraightLineCheck::new(world.clone(), prm.robot_radius, cfg.straight_line_margin);
    let t = Instant::now();
    let mut straight_map = Roadmap::build(&world, &prm, &mut sl)?;
    let straight_build = secs(t);
    let t = Instant::now();
    let straight_paths = answer(&mut straight_map, &qs, &mut sl)?;
    let straight_query = secs(t);

    let mut nav = Navigator::new(&mut *policy, cfg.navigator.clone());
    let mut env = env.clone();
    let mut value_linkage = drive(&mut nav, &mut env, "value-linkage", &value_map, &qs, &value_paths);
    (value_linkage.build_seconds, value_linkage.query_seconds) = (value_build, value_query);
    let mut straight_line = drive(&mut nav, &mut env, "straight-line", &straight_map, &qs, &straight_paths);
    (straight_line.build_seconds, straight_line.query_seconds) = (straight_build, straight_query);
    Ok(PrmComparison { value_linkage, straight_line, value_map, straight_map })
}

/// The picture of `docs/plots/prm_scene2.svg`: the default experiment on Scene 2
/// with the stand-ins ([`GoToGoal`], [`ClearanceCritic`]); the value-linkage
/// roadmap solid, the straight-line one dashed underneath, the first query the
/// value-linkage roadmap answers, and its driven trajectory. Returns the
/// comparison too. `cargo run --release -p roam-plan --example prm_experiment`
/// rewrites the file; a test checks it is current.
pub fn scene2_picture() -> Result<(PrmComparison, String), PlanError> {
    let scene = roam_sim::nav::Scene::builtin(2).map_err(|e| PlanError::Sampling(e.to_string()))?;
    let env =
        NavEnv::with_scene(Default::default(), scene).map_err(|e| PlanError::Sampling(e.to_string()))?;
    let mut critic = ClearanceCritic::for_env(&env);
    let mut policy = GoToGoal::default();
    let cfg = PrmExperimentConfig::default();
    let c = compare_prm(&env, &mut policy, &mut critic, &cfg)?;
    let mut map = c.value_map.clone();
    let mut vl = ValueLinkage::new(env.clone(), &mut policy, &mut critic, cfg.linkage.clone())?;
    let mut shown = None;
    for (s, g) in queries(&env, cfg.queries, cfg.query_seed) {
        if let Some(p) = map.query(Vec2::new(s.x, s.y), g, &mut vl)? {
            shown = Some((s, p.waypoints));
            break;
        }
    }
    drop(vl);
    let (path, traj) = match shown {
        Some((s, path)) => {
            let mut nav = Navigator::new(&mut policy, NavigatorConfig::default());
            let traj = nav.follow(&mut env.clone(), s, &path).trajectory;
            (path, traj)
        }
        None => (Vec::new(), Vec::new()),
    };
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
    Ok((c, svg))
}

fn answer(
    map: &mut Roadmap,
    qs: &[(RobotState, Vec2)],
    strategy: &mut impl EdgeValidity,
) -> Result<Vec<Option<Vec<Vec2>>>, PlanError> {
    qs.iter().map(|(s, g)| Ok(map.query(Vec2::new(s.x, s.y), *g, strategy)?.map(|p| p.waypoints))).collect()
}

fn drive<P: LocalPolicy>(
    nav: &mut Navigator<P>,
    env: &mut NavEnv,
    strategy: &'static str,
    map: &Roadmap,
    qs: &[(RobotState, Vec2)],
    paths: &[Option<Vec<Vec2>>],
) -> StrategyResult {
    let mut r = StrategyResult {
        strategy,
        edges: map.edge_count(),
        pairs_checked: map.stats().pairs_checked,
        queries: qs.len(),
        paths_found: 0,
        mean_path_length: 0.0,
        hops: 0,
        hop_successes: 0,
        goals_reached: 0,
        build_seconds: 0.0,
        query_seconds: 0.0,
    };
    let mut total_len = 0.0;
    for ((start, _), path) in qs.iter().zip(paths) {
        let Some(wps) = path else { continue };
        r.paths_found += 1;
        total_len += wps.windows(2).map(|w| (w[1] - w[0]).norm()).sum::<f64>();
        let rep = nav.follow(env, *start, wps);
        r.hops += rep.hops.len();
        r.hop_successes += rep.hops.iter().filter(|h| h.outcome == Outcome::Success).count();
        r.goals_reached += rep.reached_goal as usize;
    }
    if r.paths_found > 0 {
        r.mean_path_length = total_len / r.paths_found as f64;
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::policy::{ClearanceCritic, GoToGoal};
    use roam_sim::nav::{NavConfig, Scene};

    #[test]
    fn both_strategies_plan_and_drive_on_scene_2() {
        let env = NavEnv::with_scene(NavConfig::default(), Scene::builtin(2).unwrap()).unwrap();
        let mut critic = ClearanceCritic::for_env(&env);
        for seed in 0..3 {
            let cfg = PrmExperimentConfig {
                prm: PrmConfig { samples: 80, seed, ..Default::default() },
                queries: 8,
                query_seed: 1000 + 100 * seed,
                ..Default::default()
            };
            let c = compare_prm(&env, &mut GoToGoal::default(), &mut critic, &cfg).unwrap();
            for r in [&c.value_linkage, &c.straight_line] {
                assert_eq!(r.queries, 8);
                assert!(r.paths_found >= 6, "seed {seed}: {r:?}");
                assert!(r.edges > 100, "seed {seed}: {r:?}");
                assert!(r.hop_success_rate() > 0.8, "seed {seed}: {r:?}");
            }
            // Value linkage judges each direction: about twice the pairs.
            assert!(c.value_linkage.pairs_checked > c.straight_line.pairs_checked);
            // Same sampled points in both roadmaps.
            assert_eq!(c.value_map.nodes(), c.straight_map.nodes());
        }
    }

    #[test]
    fn config_parses_from_toml_and_rejects_bad_keys() {
        let cfg = PrmExperimentConfig::from_toml_str(
            "queries = 5\n[prm]\nsamples = 60\nk = 6\nsearch = \"dijkstra\"\n[linkage]\nheadings = 4\n",
        )
        .unwrap();
        assert_eq!((cfg.queries, cfg.prm.samples, cfg.prm.k, cfg.linkage.headings), (5, 60, 6, 4));
        assert_eq!(cfg.prm.search, crate::search::SearchAlgorithm::Dijkstra);
        assert_eq!(cfg.prm.clearance, PrmConfig::default().clearance);
        let e = PrmExperimentConfig::from_toml_str("[prm]\nsampels = 3\n").unwrap_err().to_string();
        assert!(e.contains("sampels"), "{e}");
        let e = PrmExperimentConfig::from_toml_str("[prm]\nk = 0\n").unwrap_err().to_string();
        assert!(e.contains("`k` = 0"), "{e}");
        // A bad value-linkage config is an error at construction.
        let env = NavEnv::with_scene(NavConfig::default(), Scene::builtin(2).unwrap()).unwrap();
        let c = ClearanceCritic::for_env(&env);
        let bad = ValueLinkageConfig { headings: 0, ..Default::default() };
        let e = ValueLinkage::new(env, GoToGoal::default(), c, bad).err().unwrap().to_string();
        assert!(e.contains("`headings` = 0"), "{e}");
    }

    #[test]
    fn committed_roadmap_picture_is_current() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/plots/prm_scene2.svg");
        let committed = std::fs::read_to_string(&path).expect("docs/plots/prm_scene2.svg");
        let (_, svg) = scene2_picture().unwrap();
        assert!(
            committed == svg,
            "{} is stale: run `cargo run --release -p roam-plan --example prm_experiment`",
            path.display()
        );
    }
}
