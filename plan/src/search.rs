//! Shortest paths on the roadmap (docs/paper.md §8, query phase): A* with the
//! Euclidean heuristic, and Dijkstra as the fallback for graphs whose edge costs
//! are not bounded below by the straight-line distance (where A*'s heuristic
//! would not be admissible).
//!
//! The graph is a directed adjacency list `adj[u] = [(v, cost)]` with node
//! positions `pos[u]`; eq. 27's value linkage is directional (q → q' reachable
//! does not imply q' → q), so the roadmap keeps both directions separately.

use roam_sim::nav::Vec2;
use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// Which algorithm [`shortest_path`] runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SearchAlgorithm {
    /// A* with `h(u) = ‖pos[u] − pos[goal]‖` (admissible when every edge costs at
    /// least its Euclidean length).
    #[default]
    AStar,
    /// Dijkstra (`h = 0`).
    Dijkstra,
}

/// A path as node ids from start to goal, and its total cost.
#[derive(Debug, Clone, PartialEq)]
pub struct GraphPath {
    pub nodes: Vec<usize>,
    pub cost: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Entry {
    f: f64,
    node: usize,
}
impl Eq for Entry {}
impl Ord for Entry {
    // Min-heap on f; ties broken by node id so the search is deterministic.
    fn cmp(&self, o: &Self) -> Ordering {
        o.f.total_cmp(&self.f).then_with(|| o.node.cmp(&self.node))
    }
}
impl PartialOrd for Entry {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}

/// Whether every edge costs at least the Euclidean distance between its ends
/// (up to rounding), i.e. whether A*'s heuristic is admissible.
pub fn euclidean_admissible(adj: &[Vec<(usize, f64)>], pos: &[Vec2]) -> bool {
    adj.iter()
        .enumerate()
        .all(|(u, es)| es.iter().all(|&(v, c)| c >= (pos[v] - pos[u]).norm() * (1.0 - 1e-12)))
}

/// The cheapest path `start → goal`, or `None` when the goal is unreachable.
/// `AStar` falls back to Dijkstra when [`euclidean_admissible`] is false.
pub fn shortest_path(
    adj: &[Vec<(usize, f64)>],
    pos: &[Vec2],
    start: usize,
    goal: usize,
    algorithm: SearchAlgorithm,
) -> Option<GraphPath> {
    let n = adj.len();
    if start >= n || goal >= n {
        return None;
    }
    let use_h = algorithm == SearchAlgorithm::AStar && euclidean_admissible(adj, pos);
    let h = |u: usize| if use_h { (pos[goal] - pos[u]).norm() } else { 0.0 };
    let mut g = vec![f64::INFINITY; n];
    let mut parent = vec![usize::MAX; n];
    let mut closed = vec![false; n];
    let mut open = BinaryHeap::new();
    g[start] = 0.0;
    open.push(Entry { f: h(start), node: start });
    while let Some(Entry { node: u, .. }) = open.pop() {
        if closed[u] {
            continue;
        }
        if u == goal {
            let mut nodes = vec![goal];
            let mut c = goal;
            while c != start {
                c = parent[c];
                nodes.push(c);
            }
            nodes.reverse();
            return Some(GraphPath { nodes, cost: g[goal] });
        }
        closed[u] = true;
        for &(v, c) in &adj[u] {
            let ng = g[u] + c;
            if ng < g[v] {
                g[v] = ng;
                parent[v] = u;
                open.push(Entry { f: ng + h(v), node: v });
            }
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random_graph(seed: u64, n: usize) -> (Vec<Vec<(usize, f64)>>, Vec<Vec2>) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let pos: Vec<Vec2> = (0..n).map(|_| Vec2::new(rng.random(), rng.random())).collect();
        let mut adj = vec![Vec::new(); n];
        for u in 0..n {
            for _ in 0..3 {
                let v = rng.random_range(0..n);
                if v != u {
                    // Cost ≥ Euclidean length: A* stays admissible.
                    let c = (pos[v] - pos[u]).norm() * rng.random_range(1.0..1.5);
                    adj[u].push((v, c));
                }
            }
        }
        (adj, pos)
    }

    #[test]
    fn astar_and_dijkstra_agree_on_random_graphs() {
        for seed in 0..20 {
            let (adj, pos) = random_graph(seed, 60);
            for goal in [5, 17, 59] {
                let a = shortest_path(&adj, &pos, 0, goal, SearchAlgorithm::AStar);
                let d = shortest_path(&adj, &pos, 0, goal, SearchAlgorithm::Dijkstra);
                match (a, d) {
                    (Some(a), Some(d)) => {
                        assert!((a.cost - d.cost).abs() < 1e-9, "seed {seed}: {} vs {}", a.cost, d.cost);
                        assert_eq!(a.nodes[0], 0);
                        assert_eq!(*a.nodes.last().unwrap(), goal);
                        let sum: f64 = a
                            .nodes
                            .windows(2)
                            .map(|w| {
                                adj[w[0]]
                                    .iter()
                                    .filter(|e| e.0 == w[1])
                                    .map(|e| e.1)
                                    .fold(f64::INFINITY, f64::min)
                            })
                            .sum();
                        assert!((sum - a.cost).abs() < 1e-9);
                    }
                    (None, None) => {}
                    (a, d) => panic!("seed {seed}: reachability differs: {a:?} vs {d:?}"),
                }
            }
        }
    }

    #[test]
    fn picks_the_cheaper_of_two_routes_and_respects_direction() {
        let pos = vec![Vec2::new(0.0, 0.0), Vec2::new(1.0, 1.0), Vec2::new(1.0, -0.1), Vec2::new(2.0, 0.0)];
        let mut adj = vec![Vec::new(); 4];
        let mut link = |u: usize, v: usize| {
            let c = (pos[v] - pos[u]).norm();
            adj[u].push((v, c));
        };
        link(0, 1);
        link(1, 3);
        link(0, 2);
        link(2, 3);
        let p = shortest_path(&adj, &pos, 0, 3, SearchAlgorithm::AStar).unwrap();
        assert_eq!(p.nodes, vec![0, 2, 3]);
        // Directed: nothing leads back from 3.
        assert!(shortest_path(&adj, &pos, 3, 0, SearchAlgorithm::AStar).is_none());
    }

    #[test]
    fn inadmissible_costs_fall_back_to_dijkstra() {
        let pos = vec![Vec2::new(0.0, 0.0), Vec2::new(5.0, 0.0), Vec2::new(0.0, 5.0), Vec2::new(5.0, 5.0)];
        // Costs far below Euclidean on the long detour: A* with h would be misled.
        let adj = vec![vec![(1, 10.0), (2, 0.1)], vec![(3, 0.1)], vec![(3, 0.1)], vec![]];
        assert!(!euclidean_admissible(&adj, &pos));
        let p = shortest_path(&adj, &pos, 0, 3, SearchAlgorithm::AStar).unwrap();
        assert_eq!(p.nodes, vec![0, 2, 3]);
        assert!((p.cost - 0.2).abs() < 1e-12);
    }
}
