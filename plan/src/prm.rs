//! The probabilistic roadmap of docs/paper.md §8 (paper §3.2).
//!
//! * **Learning phase** ([`Roadmap::build`]): sample `n` points uniformly in the
//!   world's free space (a robot disc plus `clearance` must fit), then for every
//!   point try to link its `k` nearest neighbours within `max_edge_length`
//!   ([`SpatialGrid`] buckets the points, so a neighbour query touches only a few
//!   cells). Whether a link is kept is the [`EdgeValidity`] strategy's call:
//!   - [`StraightLineCheck`] — the classic PRM: the robot disc swept along the
//!     segment must not touch anything;
//!   - [`ValueLinkage`] — eq. 27: the critic judges whether the local RL planner
//!     gets from `q` to `q'`.
//! * **Query phase** ([`Roadmap::query`]): insert start and goal (linked to their
//!   `k` nearest with the same strategy), search the shortest path
//!   ([`crate::search`]), return it as waypoints.
//!
//! The graph is directed: eq. 27 is a statement about `q → q'`, so a value-linkage
//! roadmap evaluates both directions separately; a symmetric strategy (straight
//! line) is evaluated once per unordered pair and adds both directions. Edge cost
//! is the Euclidean length, so A* with the Euclidean heuristic is exact.

use crate::error::PlanError;
use crate::policy::{ActionValue, LocalPolicy, ObsTransform};
use crate::search::{SearchAlgorithm, shortest_path};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use roam_sim::nav::{NavEnv, RobotState, Vec2, World};
use std::collections::HashSet;
use std::f64::consts::PI;

/// Roadmap parameters (learning and query phase). Deserialises from TOML;
/// missing keys take the defaults, unknown keys are errors.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PrmConfig {
    /// Points sampled in the learning phase. Default: `150` (an 8 m × 8 m scene).
    pub samples: usize,
    /// Nearest neighbours each point tries to link. Default: `10`.
    pub k: usize,
    /// Robot disc radius (m). Default: `0.2` (roam's choice, docs/paper.md §11).
    pub robot_radius: f64,
    /// Free space required around a sample beyond the robot radius (m). Default: `0.1`.
    pub clearance: f64,
    /// Longest edge tried (m); keep it within the local planner's reach. Default: `2.5`.
    pub max_edge_length: f64,
    /// Rejection-sampling attempts per requested point. Default: `500`.
    pub attempts_per_sample: u32,
    /// Seed of the sampler. Default: `0`.
    pub seed: u64,
    /// Shortest-path algorithm of the query phase. Default: A*.
    pub search: SearchAlgorithm,
}

impl Default for PrmConfig {
    fn default() -> Self {
        Self {
            samples: 150,
            k: 10,
            robot_radius: 0.2,
            clearance: 0.1,
            max_edge_length: 2.5,
            attempts_per_sample: 500,
            seed: 0,
            search: SearchAlgorithm::AStar,
        }
    }
}

impl PrmConfig {
    pub fn validate(&self) -> Result<(), PlanError> {
        let fin_pos = |v: f64| v.is_finite() && v > 0.0;
        if !(1..=1_000_000).contains(&self.samples) {
            return Err(PlanError::config("samples", self.samples, "1 ..= 1000000"));
        }
        if !(1..=1000).contains(&self.k) {
            return Err(PlanError::config("k", self.k, "1 ..= 1000"));
        }
        if !fin_pos(self.robot_radius) {
            return Err(PlanError::config("robot_radius", self.robot_radius, "(0, ∞)"));
        }
        if !(self.clearance.is_finite() && self.clearance >= 0.0) {
            return Err(PlanError::config("clearance", self.clearance, "[0, ∞)"));
        }
        if !fin_pos(self.max_edge_length) {
            return Err(PlanError::config("max_edge_length", self.max_edge_length, "(0, ∞)"));
        }
        if self.attempts_per_sample == 0 {
            return Err(PlanError::config("attempts_per_sample", 0, "≥ 1"));
        }
        Ok(())
    }
}

/// Decides whether the roadmap links `from → to`.
pub trait EdgeValidity {
    /// A short name for reports ("straight-line", "value-linkage").
    fn name(&self) -> &'static str;
    /// Whether `from → to` is traversable.
    fn linkable(&mut self, from: Vec2, to: Vec2) -> bool;
    /// Whether `linkable(a, b) == linkable(b, a)` always (then each unordered
    /// pair is evaluated once).
    fn symmetric(&self) -> bool {
        false
    }
}

impl<T: EdgeValidity + ?Sized> EdgeValidity for &mut T {
    fn name(&self) -> &'static str {
        (**self).name()
    }
    fn linkable(&mut self, from: Vec2, to: Vec2) -> bool {
        (**self).linkable(from, to)
    }
    fn symmetric(&self) -> bool {
        (**self).symmetric()
    }
}

/// The classic PRM link: the robot disc (radius `robot_radius + margin`) swept
/// along the segment touches nothing. The sweep is checked at points `resolution`
/// apart (default a quarter of the robot radius) with the disc inflated by
/// `resolution / 2`: every point of the segment is within `resolution / 2` of a
/// checked point, so no collision of the swept disc is ever missed (the check is
/// conservative by at most `resolution / 2`).
#[derive(Debug, Clone)]
pub struct StraightLineCheck {
    world: World,
    radius: f64,
    resolution: f64,
    /// Segment checks done (for reports).
    pub checks: u64,
}

impl StraightLineCheck {
    pub fn new(world: World, robot_radius: f64, margin: f64) -> Self {
        Self { world, radius: robot_radius + margin, resolution: robot_radius / 4.0, checks: 0 }
    }
    pub fn with_resolution(mut self, resolution: f64) -> Self {
        self.resolution = resolution;
        self
    }
    /// Whether the swept disc along `a → b` is collision-free.
    pub fn segment_free(&self, a: Vec2, b: Vec2) -> bool {
        let len = (b - a).norm();
        let steps = (len / self.resolution).ceil().max(1.0) as usize;
        let r = self.radius + self.resolution / 2.0;
        (0..=steps).all(|i| !self.world.disc_collides(a + (b - a) * (i as f64 / steps as f64), r))
    }
}

impl EdgeValidity for StraightLineCheck {
    fn name(&self) -> &'static str {
        "straight-line"
    }
    fn linkable(&mut self, from: Vec2, to: Vec2) -> bool {
        self.checks += 1;
        self.segment_free(from, to)
    }
    fn symmetric(&self) -> bool {
        true
    }
}

/// Parameters of eq. 27 (TOML as [`PrmConfig`]).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ValueLinkageConfig {
    /// `m`: headings sampled at `q`. Default: `8`.
    pub headings: usize,
    /// `P_th`: link when `P(q, q') ≥ P_th`. Default: `0.0` (with eq. 19's
    /// `R_s = 100`, `R_f = −100`, a positive Q means success is expected).
    pub threshold: f32,
    /// Longest pair judged (m): the local planner's reach (a hop is one
    /// local-planning episode; the critic was trained on goals this close and the
    /// lidar sees 3.5 m). Longer pairs are never linked. Default: `2.5`.
    pub max_reach: f64,
    /// Seed of the heading sampler. Default: `0`.
    pub seed: u64,
    /// How the `m` headings are drawn. Default: `"stratified"`.
    pub sampling: HeadingSampling,
}

impl Default for ValueLinkageConfig {
    fn default() -> Self {
        Self { headings: 8, threshold: 0.0, max_reach: 2.5, seed: 0, sampling: HeadingSampling::Stratified }
    }
}

/// How eq. 27's `m` poses at `q` get their headings.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum HeadingSampling {
    /// `φ_i = φ₀ + 2πi/m` with a seeded random `φ₀` per pair: the same mean as
    /// independent draws, lower variance.
    #[default]
    Stratified,
    /// `m` independent uniform headings per pair: the paper's "randomly sample m
    /// poses at position q".
    Random,
}

/// Eq. 27, value-function linkage: for `(q, q')` sample `m` headings `φ_i` at
/// `q`, build the state `s_qi` = (pose `(q, φ_i)` at rest, goal `q'`) with
/// [`NavEnv::observation_at`], take `a_qi = π(s_qi)` and average
/// `P(q, q') = (1/m) Σ Q(s_qi, a_qi)`. Link when `P ≥ P_th`.
///
/// The paper prints `P(q, q') ≤ P_th`, but its own text says "the larger the
/// action state value … the higher the probability that q to q' is reachable",
/// so roam links on `≥` (docs/paper.md §8, §12).
///
/// Headings are drawn as [`ValueLinkageConfig::sampling`] says: stratified
/// (`φ_i = φ₀ + 2πi/m` with a seeded random `φ₀` per pair, lower variance than `m`
/// independent draws and the same mean) or, as the paper words it, `m` random ones.
/// The `m` states are built into one buffer and evaluated with one
/// `act_batch` / `q_batch` call each.
pub struct ValueLinkage<P, C> {
    env: NavEnv,
    policy: P,
    critic: C,
    cfg: ValueLinkageConfig,
    transform: Option<ObsTransform>,
    rng: ChaCha8Rng,
    raw: Vec<f32>,
    net: Vec<f32>,
    actions: Vec<f32>,
    values: Vec<f32>,
    /// Pairs evaluated with eq. 27 (for reports).
    pub evaluations: u64,
}

impl<P: LocalPolicy, C: ActionValue> ValueLinkage<P, C> {
    pub fn new(env: NavEnv, policy: P, critic: C, cfg: ValueLinkageConfig) -> Result<Self, PlanError> {
        if !(1..=4096).contains(&cfg.headings) {
            return Err(PlanError::config("headings", cfg.headings, "1 ..= 4096"));
        }
        if !cfg.threshold.is_finite() {
            return Err(PlanError::config("threshold", cfg.threshold, "a finite number"));
        }
        if !(cfg.max_reach.is_finite() && cfg.max_reach > 0.0) {
            return Err(PlanError::config("max_reach", cfg.max_reach, "(0, ∞)"));
        }
        let m = cfg.headings;
        let raw_dim = env.config().obs_dim();
        Ok(Self {
            rng: ChaCha8Rng::seed_from_u64(cfg.seed),
            raw: vec![0.0; m * raw_dim],
            net: Vec::new(),
            actions: vec![0.0; m * 2],
            values: vec![0.0; m],
            env,
            policy,
            critic,
            cfg,
            transform: None,
            evaluations: 0,
        })
    }

    /// Applies `t` to every probe observation before the policy and critic see it.
    pub fn with_transform(mut self, t: ObsTransform) -> Self {
        self.net = vec![0.0; self.cfg.headings * t.out_dim()];
        self.transform = Some(t);
        self
    }

    pub fn config(&self) -> &ValueLinkageConfig {
        &self.cfg
    }

    /// Gives the env, policy and critic back.
    pub fn into_parts(self) -> (NavEnv, P, C) {
        (self.env, self.policy, self.critic)
    }

    /// `P(q, q')` of eq. 27.
    pub fn weight(&mut self, q: Vec2, q2: Vec2) -> f32 {
        self.evaluations += 1;
        let m = self.cfg.headings;
        let raw_dim = self.env.config().obs_dim();
        let phi0 = self.rng.random_range(-PI..PI);
        for i in 0..m {
            let phi = match self.cfg.sampling {
                HeadingSampling::Stratified => phi0 + 2.0 * PI * i as f64 / m as f64,
                HeadingSampling::Random if i == 0 => phi0,
                HeadingSampling::Random => self.rng.random_range(-PI..PI),
            };
            let yaw = roam_sim::nav::geometry::wrap_angle(phi);
            let s = RobotState { x: q.x, y: q.y, yaw, v: 0.0, w: 0.0 };
            self.env.observation_at(s, q2, &mut self.raw[i * raw_dim..(i + 1) * raw_dim]);
        }
        let (obs, dim): (&[f32], usize) = match &mut self.transform {
            Some(t) => {
                let d = t.out_dim();
                for (r, o) in self.raw.chunks_exact(raw_dim).zip(self.net.chunks_exact_mut(d)) {
                    t.apply(r, o);
                }
                (&self.net, d)
            }
            None => (&self.raw, raw_dim),
        };
        self.policy.act_batch(obs, dim, &mut self.actions);
        self.critic.q_batch(obs, dim, &self.actions, 2, &mut self.values);
        self.values.iter().sum::<f32>() / m as f32
    }
}

impl<P: LocalPolicy, C: ActionValue> EdgeValidity for ValueLinkage<P, C> {
    fn name(&self) -> &'static str {
        "value-linkage"
    }
    fn linkable(&mut self, from: Vec2, to: Vec2) -> bool {
        if (to - from).norm() > self.cfg.max_reach {
            return false;
        }
        self.weight(from, to) >= self.cfg.threshold // ≥, not the paper's printed ≤ (see above)
    }
}

/// Points bucketed in square cells for k-nearest-neighbour queries.
#[derive(Debug, Clone)]
pub struct SpatialGrid {
    lo: Vec2,
    cell: f64,
    nx: usize,
    ny: usize,
    buckets: Vec<Vec<usize>>,
}

impl SpatialGrid {
    /// An empty grid over the box `[lo, hi]` with square cells of side `cell`.
    pub fn new(lo: Vec2, hi: Vec2, cell: f64) -> Self {
        let nx = (((hi.x - lo.x) / cell).ceil() as usize).max(1);
        let ny = (((hi.y - lo.y) / cell).ceil() as usize).max(1);
        Self { lo, cell, nx, ny, buckets: vec![Vec::new(); nx * ny] }
    }

    fn cell_of(&self, p: Vec2) -> (i64, i64) {
        let cx = (((p.x - self.lo.x) / self.cell).floor() as i64).clamp(0, self.nx as i64 - 1);
        let cy = (((p.y - self.lo.y) / self.cell).floor() as i64).clamp(0, self.ny as i64 - 1);
        (cx, cy)
    }

    pub fn insert(&mut self, id: usize, p: Vec2) {
        let (cx, cy) = self.cell_of(p);
        self.buckets[cy as usize * self.nx + cx as usize].push(id);
    }

    /// Removes `id` (inserted at `p`).
    pub fn remove(&mut self, id: usize, p: Vec2) {
        let (cx, cy) = self.cell_of(p);
        self.buckets[cy as usize * self.nx + cx as usize].retain(|&j| j != id);
    }

    /// The (at most) `k` points nearest to `p` within `max_dist`, nearest first
    /// (ties by id), excluding `skip`. `points[id]` is the position of `id`.
    pub fn knn(&self, points: &[Vec2], p: Vec2, k: usize, max_dist: f64, skip: Option<usize>) -> Vec<usize> {
        let mut best: Vec<(f64, usize)> = Vec::with_capacity(k + 1);
        let (cx, cy) = self.cell_of(p);
        let max_ring = self.nx.max(self.ny) as i64;
        for ring in 0..=max_ring {
            for j in (cy - ring)..=(cy + ring) {
                for i in (cx - ring)..=(cx + ring) {
                    let on_ring = (i - cx).abs() == ring || (j - cy).abs() == ring;
                    if !on_ring || i < 0 || j < 0 || i >= self.nx as i64 || j >= self.ny as i64 {
                        continue;
                    }
                    for &id in &self.buckets[j as usize * self.nx + i as usize] {
                        if Some(id) == skip {
                            continue;
                        }
                        let d = (points[id] - p).norm();
                        if d > max_dist {
                            continue;
                        }
                        let pos = best.partition_point(|&(bd, bid)| (bd, bid) < (d, id));
                        if pos < k {
                            best.insert(pos, (d, id));
                            best.truncate(k);
                        }
                    }
                }
            }
            // Cells outside ring `ring` are at least `ring · cell` away from `p`.
            let reach = ring as f64 * self.cell;
            if reach > max_dist || (best.len() == k && best[k - 1].0 <= reach) {
                break;
            }
        }
        best.into_iter().map(|(_, id)| id).collect()
    }
}

/// Counters of one build.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct BuildStats {
    /// Directed pairs judged by the strategy (a symmetric strategy's one check
    /// counts once).
    pub pairs_checked: usize,
    /// Directed edges in the roadmap.
    pub edges: usize,
}

/// A path through the roadmap.
#[derive(Debug, Clone, PartialEq)]
pub struct RoadmapPath {
    /// Start, intermediate roadmap points, goal.
    pub waypoints: Vec<Vec2>,
    pub length: f64,
}

/// The roadmap: sampled points and directed, length-weighted edges.
#[derive(Debug, Clone)]
pub struct Roadmap {
    cfg: PrmConfig,
    nodes: Vec<Vec2>,
    adj: Vec<Vec<(usize, f64)>>,
    grid: SpatialGrid,
    world: World,
    stats: BuildStats,
}

impl Roadmap {
    /// Learning phase: samples `cfg.samples` free points and links k-nearest
    /// pairs that `strategy` accepts.
    pub fn build(
        world: &World,
        cfg: &PrmConfig,
        strategy: &mut impl EdgeValidity,
    ) -> Result<Roadmap, PlanError> {
        cfg.validate()?;
        let (lo, hi) = world.extent();
        let m = cfg.robot_radius + cfg.clearance;
        if hi.x - lo.x <= 2.0 * m || hi.y - lo.y <= 2.0 * m {
            return Err(PlanError::Sampling(format!(
                "the world's extent is smaller than the robot disc with clearance ({m} m)"
            )));
        }
        let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
        let mut nodes = Vec::with_capacity(cfg.samples);
        let budget = cfg.samples as u64 * cfg.attempts_per_sample as u64;
        let mut tries = 0u64;
        while nodes.len() < cfg.samples {
            if tries == budget {
                return Err(PlanError::Sampling(format!(
                    "only {} of `samples` = {} free points found in {budget} attempts (robot_radius {} + clearance {}); \
                     lower `samples` or `clearance`",
                    nodes.len(),
                    cfg.samples,
                    cfg.robot_radius,
                    cfg.clearance
                )));
            }
            tries += 1;
            let p = Vec2::new(rng.random_range(lo.x + m..hi.x - m), rng.random_range(lo.y + m..hi.y - m));
            if !world.disc_collides(p, m) {
                nodes.push(p);
            }
        }
        // Cells about the mean spacing of the samples: a k-NN query then visits a
        // handful of cells.
        let area = (hi.x - lo.x) * (hi.y - lo.y);
        let cell = (area * cfg.k as f64 / cfg.samples as f64).sqrt().clamp(1e-3, cfg.max_edge_length);
        let mut grid = SpatialGrid::new(lo, hi, cell);
        for (i, p) in nodes.iter().enumerate() {
            grid.insert(i, *p);
        }
        let mut map = Roadmap {
            cfg: cfg.clone(),
            adj: vec![Vec::new(); nodes.len()],
            nodes,
            grid,
            world: world.clone(),
            stats: BuildStats::default(),
        };
        let mut seen = HashSet::new();
        for u in 0..map.nodes.len() {
            map.link_neighbours(u, strategy, &mut seen);
        }
        map.stats.edges = map.adj.iter().map(Vec::len).sum();
        Ok(map)
    }

    /// Tries `u ↔ v` for the k nearest `v` of `u`, each directed pair once.
    fn link_neighbours(
        &mut self,
        u: usize,
        strategy: &mut impl EdgeValidity,
        seen: &mut HashSet<(usize, usize)>,
    ) {
        let near = self.grid.knn(&self.nodes, self.nodes[u], self.cfg.k, self.cfg.max_edge_length, Some(u));
        for v in near {
            let len = (self.nodes[v] - self.nodes[u]).norm();
            if strategy.symmetric() {
                if seen.insert((u.min(v), u.max(v))) {
                    self.stats.pairs_checked += 1;
                    if strategy.linkable(self.nodes[u], self.nodes[v]) {
                        self.adj[u].push((v, len));
                        self.adj[v].push((u, len));
                    }
                }
            } else {
                for (a, b) in [(u, v), (v, u)] {
                    if seen.insert((a, b)) {
                        self.stats.pairs_checked += 1;
                        if strategy.linkable(self.nodes[a], self.nodes[b]) {
                            self.adj[a].push((b, len));
                        }
                    }
                }
            }
        }
    }

    pub fn config(&self) -> &PrmConfig {
        &self.cfg
    }
    pub fn nodes(&self) -> &[Vec2] {
        &self.nodes
    }
    /// `adj[u] = [(v, length)]`: the directed edges out of `u`.
    pub fn adjacency(&self) -> &[Vec<(usize, f64)>] {
        &self.adj
    }
    pub fn stats(&self) -> BuildStats {
        self.stats
    }
    /// Directed edges.
    pub fn edge_count(&self) -> usize {
        self.adj.iter().map(Vec::len).sum()
    }
    /// Unordered pairs linked in at least one direction (for pictures).
    pub fn undirected_edges(&self) -> Vec<(Vec2, Vec2)> {
        let mut set = std::collections::BTreeSet::new();
        for (u, es) in self.adj.iter().enumerate() {
            for &(v, _) in es {
                set.insert((u.min(v), u.max(v)));
            }
        }
        set.into_iter().map(|(u, v)| (self.nodes[u], self.nodes[v])).collect()
    }

    /// Query phase: inserts `start` and `goal`, links them to their k nearest
    /// with `strategy` (both directions), and returns the shortest path, or
    /// `None` when the goal is not reachable on the roadmap. The roadmap is left
    /// as it was. Errors when start or goal is not in free space.
    pub fn query(
        &mut self,
        start: Vec2,
        goal: Vec2,
        strategy: &mut impl EdgeValidity,
    ) -> Result<Option<RoadmapPath>, PlanError> {
        for (what, p) in [("start", start), ("goal", goal)] {
            if self.world.disc_collides(p, self.cfg.robot_radius) {
                return Err(PlanError::NotFree { what, x: p.x, y: p.y, radius: self.cfg.robot_radius });
            }
        }
        let base = self.nodes.len();
        let mut seen = HashSet::new();
        for p in [start, goal] {
            let id = self.nodes.len();
            self.nodes.push(p);
            self.adj.push(Vec::new());
            self.grid.insert(id, p);
            self.link_neighbours(id, strategy, &mut seen);
        }
        let found = shortest_path(&self.adj, &self.nodes, base, base + 1, self.cfg.search);
        let path = found.map(|p| RoadmapPath {
            waypoints: p.nodes.iter().map(|&i| self.nodes[i]).collect(),
            length: p.cost,
        });
        // Remove the two query nodes and every edge into them.
        for id in [base + 1, base] {
            self.grid.remove(id, self.nodes[id]);
        }
        self.nodes.truncate(base);
        self.adj.truncate(base);
        for es in &mut self.adj {
            es.retain(|&(v, _)| v < base);
        }
        Ok(path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::policy::{ClearanceCritic, GoToGoal};
    use roam_sim::nav::world::Arena;
    use roam_sim::nav::{NavConfig, Scene, Shape};

    fn brute_knn(points: &[Vec2], p: Vec2, k: usize, max_dist: f64, skip: usize) -> Vec<usize> {
        let mut v: Vec<(f64, usize)> = points
            .iter()
            .enumerate()
            .filter(|(i, q)| *i != skip && (**q - p).norm() <= max_dist)
            .map(|(i, q)| ((*q - p).norm(), i))
            .collect();
        v.sort_by(|a, b| a.partial_cmp(b).unwrap());
        v.into_iter().take(k).map(|x| x.1).collect()
    }

    #[test]
    fn grid_knn_matches_brute_force() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let pts: Vec<Vec2> =
            (0..400).map(|_| Vec2::new(rng.random_range(0.0..8.0), rng.random_range(0.0..8.0))).collect();
        for cell in [0.3, 1.0, 3.0] {
            let mut g = SpatialGrid::new(Vec2::new(0.0, 0.0), Vec2::new(8.0, 8.0), cell);
            for (i, p) in pts.iter().enumerate() {
                g.insert(i, *p);
            }
            for (i, p) in pts.iter().enumerate().step_by(7) {
                for (k, md) in [(1, 10.0), (10, 2.5), (25, 0.8)] {
                    assert_eq!(
                        g.knn(&pts, *p, k, md, Some(i)),
                        brute_knn(&pts, *p, k, md, i),
                        "cell {cell} k {k}"
                    );
                }
            }
        }
    }

    fn wall_world() -> World {
        // A wall across the middle with a gap at the top.
        World::new(
            Some(Arena { min: Vec2::new(0.0, 0.0), max: Vec2::new(6.0, 6.0) }),
            vec![Shape::Segment { a: Vec2::new(3.0, 0.0), b: Vec2::new(3.0, 4.5) }],
            vec![],
            None,
        )
    }

    #[test]
    fn straight_line_check_is_exact_up_to_half_a_step() {
        let w = wall_world();
        let c = StraightLineCheck::new(w, 0.2, 0.0);
        assert!(!c.segment_free(Vec2::new(1.0, 2.0), Vec2::new(5.0, 2.0))); // through the wall
        assert!(c.segment_free(Vec2::new(1.0, 5.2), Vec2::new(5.0, 5.2))); // through the gap
        // Grazing the wall's top end: a disc centre passing 0.15 m above (x = 3, y = 4.65)
        // touches it; 0.3 m above does not.
        assert!(!c.segment_free(Vec2::new(2.0, 4.65), Vec2::new(4.0, 4.65)));
        assert!(c.segment_free(Vec2::new(2.0, 4.8), Vec2::new(4.0, 4.8)));
        // Conservative: any sampled disc collision along a fine reference sweep is seen.
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let w = wall_world();
        for _ in 0..300 {
            let a = Vec2::new(rng.random_range(0.3..5.7), rng.random_range(0.3..5.7));
            let b = Vec2::new(rng.random_range(0.3..5.7), rng.random_range(0.3..5.7));
            let fine = (0..=2000).all(|i| !w.disc_collides(a + (b - a) * (i as f64 / 2000.0), 0.2));
            if !fine {
                assert!(!c.segment_free(a, b), "{a:?} → {b:?} collides but was accepted");
            }
        }
    }

    #[test]
    fn straight_line_roadmap_finds_the_way_round_the_wall() {
        let w = wall_world();
        let cfg = PrmConfig { samples: 80, k: 8, seed: 4, ..Default::default() };
        let mut check = StraightLineCheck::new(w.clone(), cfg.robot_radius, 0.0);
        let mut map = Roadmap::build(&w, &cfg, &mut check).unwrap();
        assert_eq!(map.nodes().len(), 80);
        assert!(map.edge_count() > 80);
        assert!(map.nodes().iter().all(|p| !w.disc_collides(*p, 0.3)));
        // Every edge is free and no longer than the limit.
        for (u, es) in map.adjacency().iter().enumerate() {
            for &(v, len) in es {
                assert!(len <= cfg.max_edge_length);
                assert!(check.segment_free(map.nodes()[u], map.nodes()[v]));
            }
        }
        let (s, g) = (Vec2::new(1.0, 1.0), Vec2::new(5.0, 1.0));
        let path = map.query(s, g, &mut check).unwrap().expect("a path around the wall");
        assert_eq!(path.waypoints[0], s);
        assert_eq!(*path.waypoints.last().unwrap(), g);
        // It must go over the gap (y > 4.5) somewhere, and be longer than the straight line.
        assert!(path.waypoints.iter().any(|p| p.y > 4.5));
        assert!(path.length > (g - s).norm() + 2.0);
        for w2 in path.waypoints.windows(2) {
            assert!(check.segment_free(w2[0], w2[1]));
        }
        // The query left the roadmap as it was.
        assert_eq!(map.nodes().len(), 80);
        // Same seed, same roadmap.
        let map2 = Roadmap::build(&w, &cfg, &mut check).unwrap();
        assert_eq!(map2.nodes(), map.nodes());
        assert_eq!(map2.adjacency(), map.adjacency());
        // Bad query points are errors.
        assert!(matches!(map.query(Vec2::new(3.0, 2.0), g, &mut check), Err(PlanError::NotFree { .. })));
    }

    #[test]
    fn bad_config_is_a_clear_error() {
        let w = wall_world();
        let mut check = StraightLineCheck::new(w.clone(), 0.2, 0.0);
        let e = Roadmap::build(&w, &PrmConfig { k: 0, ..Default::default() }, &mut check).unwrap_err();
        assert!(e.to_string().contains("`k` = 0"), "{e}");
        let e =
            Roadmap::build(&w, &PrmConfig { clearance: 5.0, ..Default::default() }, &mut check).unwrap_err();
        assert!(e.to_string().contains("smaller than the robot disc"), "{e}");
    }

    fn scene2_env() -> NavEnv {
        NavEnv::with_scene(NavConfig::default(), Scene::builtin(2).unwrap()).unwrap()
    }

    #[test]
    fn value_linkage_rejects_pairs_behind_obstacles_and_accepts_open_ones() {
        let env = scene2_env();
        let critic = ClearanceCritic::for_env(&env);
        let mut vl =
            ValueLinkage::new(env, GoToGoal::default(), critic, ValueLinkageConfig::default()).unwrap();
        // Across the disc obstacle at (4, 4), r = 0.5: blocked.
        let (a, b) = (Vec2::new(3.0, 4.0), Vec2::new(5.0, 4.0));
        assert!(vl.weight(a, b) < 0.0);
        assert!(!vl.linkable(a, b));
        // Open space south of it: reachable, and nearer goals score higher.
        let (a, b, c) = (Vec2::new(4.5, 0.7), Vec2::new(5.5, 0.7), Vec2::new(6.5, 0.7));
        let (wb, wc) = (vl.weight(a, b), vl.weight(a, c));
        assert!(wb > wc && wc > 0.0, "{wb} {wc}");
        assert!(vl.linkable(a, b));
        // Beyond the reach: never linked, not even evaluated.
        let before = vl.evaluations;
        assert!(!vl.linkable(Vec2::new(0.5, 0.5), Vec2::new(7.5, 0.5)));
        assert_eq!(vl.evaluations, before);
    }

    #[test]
    fn obs_transform_reaches_policy_and_critic() {
        struct Dim(usize);
        impl LocalPolicy for Dim {
            fn act(&mut self, obs: &[f32], a: &mut [f32]) {
                assert_eq!(obs.len(), self.0);
                a.fill(0.0);
            }
        }
        impl ActionValue for Dim {
            fn q(&mut self, obs: &[f32], _a: &[f32]) -> f32 {
                assert_eq!(obs.len(), self.0);
                obs[0]
            }
        }
        let env = scene2_env();
        // A 3-D "reduction": [ρ, θ, 1].
        let t = ObsTransform::new(3, |raw: &[f32], out: &mut [f32]| {
            let n = raw.len() - 4;
            out.copy_from_slice(&[raw[n], raw[n + 1], 1.0]);
        });
        let mut vl =
            ValueLinkage::new(env, Dim(3), Dim(3), ValueLinkageConfig::default()).unwrap().with_transform(t);
        let w = vl.weight(Vec2::new(1.0, 1.0), Vec2::new(1.0, 2.5));
        assert!((w - 1.5).abs() < 1e-5, "mean ρ = {w}");
    }

    /// A critic that scores the heading only: `cos θ` of the goal's bearing.
    struct BearingCritic;
    impl ActionValue for BearingCritic {
        fn q(&mut self, obs: &[f32], _a: &[f32]) -> f32 {
            obs[obs.len() - 3].cos()
        }
    }

    #[test]
    fn stratified_headings_cover_the_circle_and_random_ones_are_independent_draws() {
        let cfg = |sampling| ValueLinkageConfig { headings: 4, sampling, seed: 5, ..Default::default() };
        let (q, goal) = (Vec2::new(1.0, 1.0), Vec2::new(2.0, 1.5));
        let weights = |sampling| {
            let mut vl =
                ValueLinkage::new(scene2_env(), GoToGoal::default(), BearingCritic, cfg(sampling)).unwrap();
            (0..20).map(|_| vl.weight(q, goal)).collect::<Vec<f32>>()
        };
        // Four headings a quarter turn apart: their bearings' cosines cancel, whatever φ₀.
        assert!(weights(HeadingSampling::Stratified).iter().all(|w| w.abs() < 1e-5));
        // Four independent headings do not: the mean varies from pair to pair, within [-1, 1].
        let random = weights(HeadingSampling::Random);
        assert!(random.iter().all(|w| w.abs() <= 1.0));
        assert!(random.iter().filter(|w| w.abs() > 1e-3).count() >= 18, "{random:?}");
        // Seeded: the same draws again.
        assert_eq!(random, weights(HeadingSampling::Random));
        let parsed: ValueLinkageConfig = toml::from_str("sampling = \"random\"").unwrap();
        assert_eq!(parsed.sampling, HeadingSampling::Random);
    }
}
