//! The 2-D lidar: `N` beams spread evenly over a field of view, each returning the
//! exact distance to the first thing it meets, capped at the maximum range and
//! floored at the minimum range, with optional Gaussian range noise.
//!
//! Beam `i` points at angle `−fov/2 + (i + ½)·fov/N` in the robot frame
//! (counter-clockwise positive, 0 = straight ahead). Over 360° that runs from just
//! behind the robot, through its right, the front and its left, back to behind; the
//! layout is mirror-symmetric about the heading, and an odd `N` has a beam straight
//! ahead.
//!
//! Speed (one scan per env step, so it dominates the simulator's cost). The arena
//! walls go beam by beam: from inside a box a beam faces exactly two walls (one
//! per axis), so one branch-free loop over the beams, which the compiler
//! vectorises, tests both and initialises the ranges with no sector bounds to
//! compute. The obstacles go *obstacle by obstacle*: each obstacle's bounding
//! circle, seen from the robot, covers an angular sector `φ ± α`; only the beams
//! inside it are tested, exactly, against the shape. Obstacles beyond
//! `max_range + R` are skipped outright. `φ` comes from [`fast_atan2`] with a
//! margin larger than its error bound and `α` from the upper bound `tan α`, so
//! culling never drops a beam that hits. Everything is intersected in the robot
//! frame, where the beam directions are precomputed constants: circles directly,
//! rectangles and polygons through their front-facing edges only (their outlines
//! transformed once per scan, not per beam), one edge at a time over the sector's
//! beams (again a plain loop that vectorises). Every reading is the same
//! quotient whichever order the tests run in, and the minimum is exact, so the
//! culling changes which tests run, never a range. Grid worlds trace each beam
//! with the exact Amanatides–Woo traversal (see `grid`), stopping at the nearest
//! shape hit so far. Nothing is allocated per scan.

use super::geometry::{FAST_ATAN2_MAX_ERR, Shape, Vec2, ceil_i64, fast_atan2, floor_i64, sin_cos};
use super::grid::OccupancyGrid;
use super::world::{Arena, World};
use rand::Rng;
use rand_distr::{Distribution, Normal};
use std::f64::consts::{FRAC_PI_2, PI};
use std::ops::Range;

/// Lidar parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct LidarConfig {
    pub beams: usize,
    /// Field of view in radians, in `(0, 2π]`.
    pub fov: f64,
    pub min_range: f64,
    pub max_range: f64,
    /// Standard deviation of additive Gaussian range noise (m); 0 = exact.
    pub noise_std: f64,
}

/// Margin added to every culling sector (radians): covers the error of the two
/// `fast_atan2` calls that bound it, with room to spare.
const SECTOR_MARGIN: f64 = 3.0 * FAST_ATAN2_MAX_ERR;

/// A lidar with its precomputed beam directions and range buffer.
#[derive(Debug, Clone)]
pub struct Lidar {
    cfg: LidarConfig,
    full_circle: bool,
    /// Angle of beam 0 and the spacing.
    start: f64,
    step: f64,
    inv_step: f64,
    /// Unit beam directions in the robot frame (structure of arrays).
    dir_x: Vec<f64>,
    dir_y: Vec<f64>,
    ranges: Vec<f64>,
    /// Scratch: one shape's front-facing edges in the robot frame
    /// `[a.x, a.y, e.x, e.y, a×e]` (grows to the largest shape once, then reused).
    edge_buf: Vec<[f64; 5]>,
}

impl Lidar {
    /// A lidar; `cfg` must be valid (`NavConfig::validate` checks it).
    pub fn new(cfg: LidarConfig) -> Self {
        let n = cfg.beams.max(1);
        let full_circle = cfg.fov >= 2.0 * PI - 1e-12;
        let step = cfg.fov / n as f64;
        let start = -cfg.fov / 2.0 + 0.5 * step;
        let angles: Vec<f64> = (0..n).map(|i| start + i as f64 * step).collect();
        Self {
            full_circle,
            start,
            step,
            inv_step: 1.0 / step,
            dir_x: angles.iter().map(|a| sin_cos(*a).1).collect(),
            dir_y: angles.iter().map(|a| sin_cos(*a).0).collect(),
            ranges: vec![cfg.max_range; n],
            edge_buf: Vec::with_capacity(16),
            cfg,
        }
    }

    pub fn config(&self) -> &LidarConfig {
        &self.cfg
    }
    pub fn beams(&self) -> usize {
        self.ranges.len()
    }
    /// Angle of beam `i` in the robot frame (radians).
    pub fn beam_angle(&self, i: usize) -> f64 {
        self.start + i as f64 * self.step
    }
    /// The ranges of the last scan (metres).
    pub fn ranges(&self) -> &[f64] {
        &self.ranges
    }

    /// Calls `f(range)` for the contiguous runs of beams whose angles lie in
    /// `[lo, hi]` (robot frame, radians; `lo ≥ −3π`, `hi ≤ 3π`).
    #[inline]
    fn for_beams_in(&self, lo: f64, hi: f64, mut f: impl FnMut(Range<usize>)) {
        let n = self.dir_x.len() as i64;
        if self.full_circle {
            let k_lo = ceil_i64((lo - self.start) * self.inv_step);
            let k_hi = floor_i64((hi - self.start) * self.inv_step);
            let len = k_hi - k_lo + 1;
            if len >= n {
                f(0..n as usize);
            } else if len > 0 {
                // Wrap into at most two runs (k_lo ≥ −2n, so one shift suffices).
                let mut a = k_lo;
                while a < 0 {
                    a += n;
                }
                while a >= n {
                    a -= n;
                }
                if a + len <= n {
                    f(a as usize..(a + len) as usize);
                } else {
                    f(a as usize..n as usize);
                    f(0..(a + len - n) as usize);
                }
            }
        } else {
            for shift in [-2.0 * PI, 0.0, 2.0 * PI] {
                let k_lo = ceil_i64((lo + shift - self.start) * self.inv_step).max(0);
                let k_hi = floor_i64((hi + shift - self.start) * self.inv_step).min(n - 1);
                if k_lo <= k_hi {
                    f(k_lo as usize..k_hi as usize + 1);
                }
            }
        }
    }

    /// Scans `world` from position `p` with heading of cosine `c` and sine `s`.
    /// Returns the ranges (also kept in [`Lidar::ranges`]).
    pub fn scan(&mut self, world: &World, p: Vec2, c: f64, s: f64) -> &[f64] {
        // The passes write `ranges` while reading `self`: take the buffers out for
        // the scan and put them back after.
        let mut ranges = std::mem::take(&mut self.ranges);
        let mut edge_buf = std::mem::take(&mut self.edge_buf);
        match world.arena() {
            Some(a) => self.arena_pass(a, p, c, s, &mut ranges),
            None => ranges.fill(self.cfg.max_range),
        }
        for j in 0..world.shapes().len() {
            self.shape_pass(world, j, p, c, s, &mut ranges, &mut edge_buf);
        }
        if let Some(g) = world.grid() {
            self.grid_pass(g, p, c, s, &mut ranges);
        }
        let rmin = self.cfg.min_range;
        for r in ranges.iter_mut() {
            *r = if *r < rmin { rmin } else { *r };
        }
        self.ranges = ranges;
        self.edge_buf = edge_buf;
        &self.ranges
    }

    /// Initialises every beam with the nearest arena wall (or `max_range`).
    ///
    /// Every beam against the two walls its direction faces, in one branch-free
    /// loop the compiler vectorises (two divisions per beam, no sector bounds to
    /// compute). The products are those of the wall's outward normal turned into
    /// the robot frame (`proj = d·n`: `±(x·c − y·s)` for the x walls, `±(x·s + y·c)`
    /// for the y walls, the negation exact), so each reading is the very quotient
    /// `dist / proj` a per-wall test gives. (Choosing the nearer wall first by
    /// cross-multiplying, to divide once, measured slower: the divisions pipeline.)
    fn arena_pass(&self, a: Arena, p: Vec2, c: f64, s: f64, ranges: &mut [f64]) {
        let rmax = self.cfg.max_range;
        let (xp, xm, yp, ym) = wall_distances(a, p, rmax);
        for ((r, x), y) in ranges.iter_mut().zip(&self.dir_x).zip(&self.dir_y) {
            // The beam's world direction.
            let (wx, wy) = (x * c - y * s, x * s + y * c);
            let (hx, ax) = (if wx > 0.0 { xp } else { xm }, wx.abs());
            let (hy, ay) = (if wy > 0.0 { yp } else { ym }, wy.abs());
            let tx = hx / ax;
            let ty = hy / ay;
            // A beam parallel to a wall (|w| = 0) never meets it.
            let tx = if ax > 0.0 { tx } else { f64::INFINITY };
            let ty = if ay > 0.0 { ty } else { f64::INFINITY };
            let t = if tx < rmax { tx } else { rmax };
            *r = if ty < t { ty } else { t };
        }
    }

    /// Obstacle `j`: culled by its bounding circle (beyond `max_range + R`:
    /// skipped; else only the beams of its sector `φ ± α` are tested, exactly).
    #[allow(clippy::too_many_arguments)]
    #[inline]
    fn shape_pass(
        &self,
        world: &World,
        j: usize,
        p: Vec2,
        c: f64,
        s: f64,
        ranges: &mut [f64],
        edge_buf: &mut Vec<[f64; 5]>,
    ) {
        let (shape, b) = (&world.shapes()[j], world.bounds()[j]);
        let rel = b.center - p;
        let d2 = rel.norm2();
        let r = b.radius;
        let reach = self.cfg.max_range + r;
        if d2 >= reach * reach {
            return;
        }
        let c2 = d2 - r * r;
        // World vector → robot frame.
        let to_robot = |v: Vec2| Vec2::new(c * v.x + s * v.y, -s * v.x + c * v.y);
        let rl = to_robot(rel);
        let (dx, dy) = (&self.dir_x, &self.dir_y);
        if let Shape::Circle { .. } = shape {
            if c2 <= 0.0 {
                // Inside the disc (a collision): every beam reads 0.
                ranges.fill(0.0);
                return;
            }
            let (lo, hi) = sector(rl, r, c2);
            self.for_beams_in(lo, hi, |run| {
                circle_run(rl, c2, &mut ranges[run.clone()], &dx[run.clone()], &dy[run])
            });
            return;
        }
        if c2 <= 0.0 && shape.distance(p) == 0.0 {
            // Inside a filled shape or on a wall segment: every beam reads 0.
            ranges.fill(0.0);
            return;
        }
        // The shape's boundary edges in the robot frame, back faces dropped (a ray
        // entering a solid crosses a front-facing edge), then every beam of the
        // bounding sector against them.
        let (edges, closed) = world.edges_of(j);
        edge_buf.clear();
        for &(a, bb) in edges {
            let al = to_robot(a - p);
            let e = to_robot(bb - a);
            // Closed CCW outline: outward normal (e.y, −e.x) faces away iff a·n ≥ 0.
            if closed && al.x * e.y - al.y * e.x >= 0.0 {
                continue;
            }
            edge_buf.push([al.x, al.y, e.x, e.y, al.cross(e)]);
        }
        let (lo, hi) = if c2 <= 0.0 { (-3.0 * PI, 3.0 * PI) } else { sector(rl, r, c2) };
        self.for_beams_in(lo, hi, |run| {
            for edge in edge_buf.iter() {
                edge_run(edge, &mut ranges[run.clone()], &dx[run.clone()], &dy[run.clone()]);
            }
        });
    }

    /// Occupancy grid: exact traversal per beam, bounded by the hits so far.
    fn grid_pass(&self, g: &OccupancyGrid, p: Vec2, c: f64, s: f64, ranges: &mut [f64]) {
        let (dx, dy) = (&self.dir_x, &self.dir_y);
        let (_, yaw) = g.origin();
        let (sy, cy) = sin_cos(yaw);
        // Beam direction in the grid frame = rotation by (heading − yaw).
        let (cg, sg) = (c * cy + s * sy, s * cy - c * sy);
        for i in 0..ranges.len() {
            let dg = Vec2::new(cg * dx[i] - sg * dy[i], sg * dx[i] + cg * dy[i]);
            ranges[i] = g.ray_cast_grid_dir(p, dg, ranges[i]);
        }
    }

    /// Adds Gaussian noise `N(0, noise_std²)` to the last scan, clamped to
    /// `[min_range, max_range]`. A no-op when `noise_std` is 0.
    pub fn apply_noise<R: Rng>(&mut self, rng: &mut R) {
        if self.cfg.noise_std == 0.0 {
            return;
        }
        let Ok(normal) = Normal::new(0.0, self.cfg.noise_std) else {
            return; // negative or non-finite: validation rejects these configs
        };
        let (lo, hi) = (self.cfg.min_range, self.cfg.max_range);
        for r in &mut self.ranges {
            *r = (*r + normal.sample(rng)).clamp(lo, hi);
        }
    }

    /// World-frame unit direction of beam `i` for heading `(c, s)`.
    pub fn beam_dir(&self, i: usize, c: f64, s: f64) -> Vec2 {
        Vec2::new(self.dir_x[i], self.dir_y[i]).rotate_cs(c, s)
    }
}

/// Distances from `p` to the arena walls `x = max.x`, `x = min.x`, `y = max.y`,
/// `y = min.y` along their outward normals: ∞ for a wall at or beyond `rmax`
/// (never seen), 0 for one the robot is past.
#[inline]
fn wall_distances(a: Arena, p: Vec2, rmax: f64) -> (f64, f64, f64, f64) {
    let seen = |dist: f64| if dist >= rmax { f64::INFINITY } else { dist.max(0.0) };
    (seen(a.max.x - p.x), seen(p.x - a.min.x), seen(a.max.y - p.y), seen(p.y - a.min.y))
}

/// The beams (robot frame) that can meet a bounding circle of radius `r` whose
/// centre is at `rl` with `c2 = |rl|² − r² > 0`: the sector `φ ± α`, `α` the
/// half-angle the circle subtends. `α = atan(r/√c2)` is bounded above by
/// `r/√c2` (`atan z ≤ z`), which costs one division instead of a second
/// arctangent; the slack only adds a beam now and then, which misses.
#[inline]
fn sector(rl: Vec2, r: f64, c2: f64) -> (f64, f64) {
    let phi = fast_atan2(rl.y, rl.x);
    let alpha = (r / c2.sqrt()).min(FRAC_PI_2) + SECTOR_MARGIN;
    (phi - alpha, phi + alpha)
}

/// A run of beams (from the origin along `(dx, dy)`) against the circle at `rl`
/// with `c2 = |rl|² − r²`: the nearer crossing where the beam meets it ahead.
#[inline]
fn circle_run(rl: Vec2, c2: f64, ranges: &mut [f64], dx: &[f64], dy: &[f64]) {
    for ((rg, x), y) in ranges.iter_mut().zip(dx).zip(dy) {
        let proj = rl.x * x + rl.y * y;
        let disc = proj * proj - c2;
        let t = proj - disc.max(0.0).sqrt();
        let t = if proj > 0.0 && disc >= 0.0 { t } else { f64::INFINITY };
        *rg = if t < *rg { t } else { *rg };
    }
}

/// A run of beams against one edge `[a.x, a.y, e.x, e.y, a×e]` (robot frame):
/// `t·d = a + u·e ⇒ t = (a×e)/(d×e), u = (a×d)/(d×e)`, a hit for `t ≥ 0` and
/// `u ∈ [0, 1]`. One edge over many beams (rather than many edges per beam) is a
/// plain loop the compiler vectorises. A parallel edge gives `u = ±∞` or NaN:
/// rejected by the test.
#[inline]
fn edge_run(&[ax, ay, ex, ey, a_cross_e]: &[f64; 5], ranges: &mut [f64], dx: &[f64], dy: &[f64]) {
    for ((rg, x), y) in ranges.iter_mut().zip(dx).zip(dy) {
        let inv = 1.0 / (x * ey - y * ex);
        let t = a_cross_e * inv;
        let u = (ax * y - ay * x) * inv;
        let hit = t >= 0.0 && (0.0..=1.0).contains(&u);
        *rg = if hit && t < *rg { t } else { *rg };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nav::geometry::{Polygon, Rect};
    use crate::nav::grid::{Cell, OccupancyGrid};
    use crate::nav::world::Arena;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use std::sync::Arc;

    fn lidar(beams: usize, fov_deg: f64) -> Lidar {
        Lidar::new(LidarConfig {
            beams,
            fov: fov_deg.to_radians(),
            min_range: 0.0,
            max_range: 3.5,
            noise_std: 0.0,
        })
    }

    /// A world with every kind of shape and a grid, for the brute-force check.
    fn mixed_world(grid_yaw: Option<f64>) -> World {
        let grid = grid_yaw.map(|yaw| {
            let mut cells = vec![Cell::Free; 80 * 80];
            for j in 30..34 {
                for i in 50..60 {
                    cells[j * 80 + i] = Cell::Occupied;
                }
            }
            // Rotated grids are shifted so they still cover most of the arena.
            Arc::new(OccupancyGrid::new(80, 80, 0.1, Vec2::new(yaw * 3.0, -yaw * 1.5), yaw, cells))
        });
        World::new(
            Some(Arena { min: Vec2::new(0.0, 0.0), max: Vec2::new(8.0, 8.0) }),
            vec![
                Shape::Circle { center: Vec2::new(3.0, 3.0), radius: 0.4 },
                Shape::Circle { center: Vec2::new(5.0, 6.0), radius: 0.06 },
                Shape::Rect(Rect::new(Vec2::new(6.0, 2.0), Vec2::new(1.2, 0.5), 0.7)),
                Shape::Segment { a: Vec2::new(1.0, 6.0), b: Vec2::new(2.5, 7.0) },
                Shape::Polygon(Polygon {
                    vertices: vec![Vec2::new(1.0, 1.0), Vec2::new(2.0, 1.2), Vec2::new(1.4, 2.0)],
                }),
            ],
            vec![],
            grid,
        )
    }

    #[test]
    fn scan_equals_brute_force_reference() {
        // The culled scan must agree with the plain per-beam reference everywhere.
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for grid_yaw in [None, Some(0.0), Some(0.3)] {
            let w = mixed_world(grid_yaw);
            for (beams, fov) in [(60, 360.0), (180, 360.0), (7, 360.0), (20, 270.0), (1, 90.0), (45, 120.0)] {
                let mut l = lidar(beams, fov);
                for _ in 0..300 {
                    let p = Vec2::new(rng.random_range(0.3..7.7), rng.random_range(0.3..7.7));
                    let h: f64 = rng.random_range(-PI..PI);
                    let (s, c) = h.sin_cos();
                    let ranges = l.scan(&w, p, c, s).to_vec();
                    for (i, r) in ranges.iter().enumerate() {
                        let d = l.beam_dir(i, c, s);
                        let want = w.ray_cast(p, d, 3.5);
                        assert!((r - want).abs() < 1e-9, "beam {i}/{beams} at {p:?} h {h}: {r} vs {want}");
                    }
                }
            }
        }
    }

    #[test]
    fn beam_layout_is_symmetric() {
        let l = lidar(5, 360.0);
        let deg: Vec<f64> = (0..5).map(|i| l.beam_angle(i).to_degrees()).collect();
        for (a, b) in deg.iter().zip([-144.0, -72.0, 0.0, 72.0, 144.0]) {
            assert!((a - b).abs() < 1e-9);
        }
        let l = lidar(60, 360.0);
        assert!((l.beam_angle(30).to_degrees() - 3.0).abs() < 1e-9);
        assert!((l.beam_angle(0).to_degrees() + 177.0).abs() < 1e-9);
    }

    #[test]
    fn wall_ranges_are_analytic() {
        let w = World::new(
            Some(Arena { min: Vec2::new(0.0, 0.0), max: Vec2::new(8.0, 8.0) }),
            vec![],
            vec![],
            None,
        );
        let mut l = Lidar::new(LidarConfig {
            beams: 4,
            fov: 2.0 * PI,
            min_range: 0.0,
            max_range: 10.0,
            noise_std: 0.0,
        });
        // 4 beams at −135°, −45°, 45°, 135°; robot at (2, 3) facing +x.
        let r = l.scan(&w, Vec2::new(2.0, 3.0), 1.0, 0.0).to_vec();
        let sq2 = 2f64.sqrt();
        let want = [2.0 * sq2, 3.0 * sq2, 5.0 * sq2, 2.0 * sq2];
        for (a, b) in r.iter().zip(want) {
            assert!((a - b).abs() < 1e-12, "{r:?}");
        }
    }

    #[test]
    fn min_range_and_noise_are_clamped() {
        let w =
            World::new(None, vec![Shape::Circle { center: Vec2::new(0.3, 0.0), radius: 0.25 }], vec![], None);
        let mut l = Lidar::new(LidarConfig {
            beams: 8,
            fov: 2.0 * PI,
            min_range: 0.12,
            max_range: 3.5,
            noise_std: 0.5,
        });
        l.scan(&w, Vec2::default(), 1.0, 0.0);
        assert!(l.ranges().iter().all(|r| *r >= 0.12));
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        l.apply_noise(&mut rng);
        assert!(l.ranges().iter().all(|r| (0.12..=3.5).contains(r)));
    }
}
