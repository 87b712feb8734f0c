//! Occupancy grids (the world model of ROS maps): a raster of square cells that
//! are free, occupied or unknown, placed in the world by an origin pose.
//!
//! Rays are traced with the exact grid traversal of Amanatides & Woo ("A fast voxel
//! traversal algorithm", 1987): the ray visits every cell it crosses, in order, and
//! the range is the exact distance at which it enters the first blocking cell — no
//! fixed-step ray marching. A disc collides when any blocking cell's square is
//! within its radius. Unknown cells and everything outside the grid block both
//! rays and the robot (the conservative reading of an unmapped area).

use super::geometry::{Vec2, floor_i64, sin_cos};

/// State of one grid cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cell {
    Free,
    Occupied,
    Unknown,
}

/// An occupancy grid. Cell `(i, j)` (column `i`, row `j`) covers
/// `[i·res, (i+1)·res) × [j·res, (j+1)·res)` in the grid frame; row 0 is the bottom
/// (ROS convention: the origin is the lower-left corner of the lower-left cell).
#[derive(Debug, Clone, PartialEq)]
pub struct OccupancyGrid {
    width: usize,
    height: usize,
    resolution: f64,
    /// World pose of the grid frame's origin: `(x, y)` and yaw (radians).
    origin: Vec2,
    yaw: f64,
    cos: f64,
    sin: f64,
    cells: Vec<Cell>,
    /// `blocked[j·width + i]`: occupied or unknown (what the simulator needs).
    blocked: Vec<bool>,
    /// Chessboard distance transform: `clear[c] = k` means every cell within
    /// Chebyshev distance `k − 1` of cell `c` is free and inside the grid (0 for
    /// blocking cells). A ray anywhere in cell `c` can therefore advance `k − 1`
    /// cells without meeting a blocking cell — the traversal skips such runs.
    clear: Vec<u16>,
}

impl OccupancyGrid {
    /// A grid from cells in row-major order, row 0 at the bottom. `cells.len()` must
    /// equal `width·height` (the map loader guarantees it).
    pub fn new(
        width: usize,
        height: usize,
        resolution: f64,
        origin: Vec2,
        yaw: f64,
        cells: Vec<Cell>,
    ) -> Self {
        assert_eq!(cells.len(), width * height, "grid cells must be width × height");
        let blocked: Vec<bool> = cells.iter().map(|c| *c != Cell::Free).collect();
        let clear = chessboard_transform(width, height, &blocked);
        let (sin, cos) = sin_cos(yaw);
        Self { width, height, resolution, origin, yaw, cos, sin, cells, blocked, clear }
    }

    pub fn width(&self) -> usize {
        self.width
    }
    pub fn height(&self) -> usize {
        self.height
    }
    pub fn resolution(&self) -> f64 {
        self.resolution
    }
    pub fn origin(&self) -> (Vec2, f64) {
        (self.origin, self.yaw)
    }
    pub fn cell(&self, i: usize, j: usize) -> Cell {
        self.cells[j * self.width + i]
    }

    /// Whether cell `(i, j)` blocks; everything outside the grid does.
    #[inline]
    pub fn blocked(&self, i: i64, j: i64) -> bool {
        if i < 0 || j < 0 || i >= self.width as i64 || j >= self.height as i64 {
            return true;
        }
        self.blocked[j as usize * self.width + i as usize]
    }

    /// A world point in grid cell units (grid frame divided by the resolution).
    #[inline]
    pub fn to_cells(&self, p: Vec2) -> Vec2 {
        (p - self.origin).rotate_cs(self.cos, -self.sin) * (1.0 / self.resolution)
    }

    /// A world direction in the grid frame.
    #[inline]
    pub fn dir_to_grid(&self, d: Vec2) -> Vec2 {
        d.rotate_cs(self.cos, -self.sin)
    }

    /// World position of the centre of cell `(i, j)`.
    pub fn cell_center(&self, i: usize, j: usize) -> Vec2 {
        let local = Vec2::new((i as f64 + 0.5) * self.resolution, (j as f64 + 0.5) * self.resolution);
        self.origin + local.rotate_cs(self.cos, self.sin)
    }

    /// The four world corners of the grid's extent, counter-clockwise.
    pub fn corners(&self) -> [Vec2; 4] {
        let (w, h) = (self.width as f64 * self.resolution, self.height as f64 * self.resolution);
        [Vec2::new(0.0, 0.0), Vec2::new(w, 0.0), Vec2::new(w, h), Vec2::new(0.0, h)]
            .map(|c| self.origin + c.rotate_cs(self.cos, self.sin))
    }

    /// Exact range along a ray from world point `o` in *grid-frame* direction `dg`
    /// (unit), up to `t_max` metres. Returns `t_max` when nothing blocks within
    /// it, 0 when `o` is in a blocking cell.
    ///
    /// Amanatides–Woo traversal, accelerated by the distance transform: in a cell
    /// whose `clear` value `k ≥ 3` the ray jumps `k − 1.001` cells at once (all of
    /// them free by construction), then traverses cell by cell again. The range is
    /// always the exact entry distance into the first blocking cell.
    pub fn ray_cast_grid_dir(&self, o: Vec2, dg: Vec2, t_max: f64) -> f64 {
        let p0 = self.to_cells(o);
        let t_max_cells = t_max / self.resolution;
        let mut t = 0.0f64; // cell units travelled from p0
        let mut p = p0;
        'jump: loop {
            let mut i = floor_i64(p.x);
            let mut j = floor_i64(p.y);
            if self.blocked(i, j) {
                return t * self.resolution;
            }
            let k = self.clear[j as usize * self.width + i as usize];
            if k >= 3 {
                t += k as f64 - 1.001;
                if t >= t_max_cells {
                    return t_max;
                }
                p = p0 + dg * t;
                continue 'jump;
            }
            // Per axis: step, parameter of the next boundary (from p), per cell.
            let (step_i, mut next_x, dt_x) = axis_setup(p.x, dg.x, i);
            let (step_j, mut next_y, dt_y) = axis_setup(p.y, dg.y, j);
            loop {
                let tn;
                if next_x < next_y {
                    tn = next_x;
                    i += step_i;
                    next_x += dt_x;
                } else {
                    tn = next_y;
                    j += step_j;
                    next_y += dt_y;
                }
                if t + tn >= t_max_cells {
                    return t_max;
                }
                if self.blocked(i, j) {
                    return (t + tn) * self.resolution;
                }
                let k = self.clear[j as usize * self.width + i as usize];
                if k >= 3 {
                    // Entered a roomy cell: jump from its boundary.
                    t += tn + k as f64 - 1.001;
                    if t >= t_max_cells {
                        return t_max;
                    }
                    p = p0 + dg * t;
                    continue 'jump;
                }
            }
        }
    }

    /// The plain Amanatides–Woo traversal, cell by cell (the reference the
    /// accelerated [`ray_cast_grid_dir`](Self::ray_cast_grid_dir) is tested against).
    pub fn ray_cast_plain(&self, o: Vec2, d: Vec2, t_max: f64) -> f64 {
        let dg = self.dir_to_grid(d);
        let p = self.to_cells(o);
        let t_max_cells = t_max / self.resolution;
        let mut i = floor_i64(p.x);
        let mut j = floor_i64(p.y);
        if self.blocked(i, j) {
            return 0.0;
        }
        let (step_i, mut next_x, dt_x) = axis_setup(p.x, dg.x, i);
        let (step_j, mut next_y, dt_y) = axis_setup(p.y, dg.y, j);
        loop {
            let t;
            if next_x < next_y {
                t = next_x;
                i += step_i;
                next_x += dt_x;
            } else {
                t = next_y;
                j += step_j;
                next_y += dt_y;
            }
            if t >= t_max_cells {
                return t_max;
            }
            if self.blocked(i, j) {
                return t * self.resolution;
            }
        }
    }

    /// Exact range along a world ray `o + t·d` (unit `d`) up to `t_max`.
    pub fn ray_cast(&self, o: Vec2, d: Vec2, t_max: f64) -> f64 {
        self.ray_cast_grid_dir(o, self.dir_to_grid(d), t_max)
    }

    /// Whether a disc of radius `r` at world point `c` overlaps a blocking cell (or
    /// leaves the grid).
    pub fn disc_blocked(&self, c: Vec2, r: f64) -> bool {
        let p = self.to_cells(c);
        let rc = r / self.resolution;
        let (i0, i1) = (floor_i64(p.x - rc), floor_i64(p.x + rc));
        let (j0, j1) = (floor_i64(p.y - rc), floor_i64(p.y + rc));
        let r2 = rc * rc;
        for j in j0..=j1 {
            // Distance from p to the row's band [j, j+1].
            let dy = (j as f64 - p.y).max(p.y - (j + 1) as f64).max(0.0);
            for i in i0..=i1 {
                if self.blocked(i, j) {
                    let dx = (i as f64 - p.x).max(p.x - (i + 1) as f64).max(0.0);
                    if dx * dx + dy * dy <= r2 {
                        return true;
                    }
                }
            }
        }
        false
    }
}

/// Two-pass chessboard (Chebyshev) distance transform of the free cells, with
/// everything outside the grid counted as blocking.
fn chessboard_transform(w: usize, h: usize, blocked: &[bool]) -> Vec<u16> {
    let mut d = vec![0u16; w * h];
    let at = |d: &[u16], i: i64, j: i64| -> u16 {
        if i < 0 || j < 0 || i >= w as i64 || j >= h as i64 { 0 } else { d[j as usize * w + i as usize] }
    };
    for j in 0..h as i64 {
        for i in 0..w as i64 {
            let c = j as usize * w + i as usize;
            if !blocked[c] {
                let m = at(&d, i - 1, j).min(at(&d, i - 1, j - 1)).min(at(&d, i, j - 1)).min(at(
                    &d,
                    i + 1,
                    j - 1,
                ));
                d[c] = m.saturating_add(1);
            }
        }
    }
    for j in (0..h as i64).rev() {
        for i in (0..w as i64).rev() {
            let c = j as usize * w + i as usize;
            if !blocked[c] {
                let m = at(&d, i + 1, j).min(at(&d, i + 1, j + 1)).min(at(&d, i, j + 1)).min(at(
                    &d,
                    i - 1,
                    j + 1,
                ));
                d[c] = d[c].min(m.saturating_add(1));
            }
        }
    }
    d
}

/// Amanatides–Woo set-up for one axis: `(step, t of the first boundary crossing,
/// t between crossings)`, in cell units along a unit-speed ray.
#[inline]
fn axis_setup(p: f64, d: f64, cell: i64) -> (i64, f64, f64) {
    if d > 0.0 {
        (1, ((cell + 1) as f64 - p) / d, 1.0 / d)
    } else if d < 0.0 {
        (-1, (cell as f64 - p) / d, -1.0 / d)
    } else {
        (0, f64::INFINITY, f64::INFINITY)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    /// 10 × 10 cells of 0.1 m, free, with a single occupied column at i = 7.
    fn column_grid(yaw: f64, origin: Vec2) -> OccupancyGrid {
        let mut cells = vec![Cell::Free; 100];
        for j in 0..10 {
            cells[j * 10 + 7] = Cell::Occupied;
        }
        OccupancyGrid::new(10, 10, 0.1, origin, yaw, cells)
    }

    #[test]
    fn ray_hits_grid_column_exactly() {
        let g = column_grid(0.0, Vec2::default());
        // From (0.25, 0.55) along +x: the column starts at x = 0.7.
        let t = g.ray_cast(Vec2::new(0.25, 0.55), Vec2::new(1.0, 0.0), 5.0);
        assert!((t - 0.45).abs() < 1e-12, "{t}");
        // At 30° from (0.25, 0.15): reaches x = 0.7 after 0.45 / cos 30°, y there
        // = 0.15 + 0.45 tan 30° ≈ 0.41, still inside the grid.
        let a = PI / 6.0;
        let t = g.ray_cast(Vec2::new(0.25, 0.15), Vec2::from_angle(a), 5.0);
        assert!((t - 0.45 / a.cos()).abs() < 1e-12, "{t}");
        // Along −x it leaves the grid at x = 0: the edge blocks.
        let t = g.ray_cast(Vec2::new(0.25, 0.55), Vec2::new(-1.0, 0.0), 5.0);
        assert!((t - 0.25).abs() < 1e-12);
        // Max range caps it.
        assert_eq!(g.ray_cast(Vec2::new(0.25, 0.55), Vec2::new(1.0, 0.0), 0.3), 0.3);
        // Inside the column: 0.
        assert_eq!(g.ray_cast(Vec2::new(0.75, 0.55), Vec2::new(1.0, 0.0), 5.0), 0.0);
    }

    #[test]
    fn rotated_and_shifted_grid() {
        // Grid rotated by 90° with origin (1, 1): grid +x is world +y, and the column
        // i = 7 lies at world y ∈ [1.7, 1.8).
        let g = column_grid(PI / 2.0, Vec2::new(1.0, 1.0));
        let t = g.ray_cast(Vec2::new(0.5, 1.2), Vec2::new(0.0, 1.0), 5.0);
        assert!((t - 0.5).abs() < 1e-9, "{t}");
    }

    #[test]
    fn accelerated_traversal_equals_plain_traversal() {
        // A 200 × 150 grid with scattered blocks, rotated and shifted: the jumping
        // traversal must return exactly what the cell-by-cell one does.
        let (w, h) = (200, 150);
        let mut cells = vec![Cell::Free; w * h];
        let mut x = 99u64;
        let mut rnd = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..60 {
            let (ci, cj) = ((rnd() * w as f64) as usize, (rnd() * h as f64) as usize);
            let (bw, bh) = (1 + (rnd() * 6.0) as usize, 1 + (rnd() * 6.0) as usize);
            for j in cj..(cj + bh).min(h) {
                for i in ci..(ci + bw).min(w) {
                    cells[j * w + i] = if rnd() < 0.2 { Cell::Unknown } else { Cell::Occupied };
                }
            }
        }
        let g = OccupancyGrid::new(w, h, 0.05, Vec2::new(-3.0, 1.0), 0.4, cells);
        let mut checked = 0;
        for _ in 0..20_000 {
            let o = g.origin().0 + Vec2::new(rnd() * 10.0, rnd() * 7.5).rotate_cs(0.4f64.cos(), 0.4f64.sin());
            let d = Vec2::from_angle(rnd() * 2.0 * PI);
            let t_max = 0.5 + rnd() * 6.0;
            let (a, b) = (g.ray_cast(o, d, t_max), g.ray_cast_plain(o, d, t_max));
            assert!((a - b).abs() < 1e-9, "{a} vs {b} from {o:?} along {d:?}");
            checked += (a < t_max) as u32;
        }
        assert!(checked > 5_000, "too few hits to be a test: {checked}");
    }

    #[test]
    fn distance_transform_is_chebyshev() {
        let mut cells = vec![Cell::Free; 7 * 7];
        cells[3 * 7 + 3] = Cell::Occupied;
        let g = OccupancyGrid::new(7, 7, 1.0, Vec2::default(), 0.0, cells);
        // Centre blocked; its ring is 1; the border ring is 1 (outside blocks).
        assert_eq!(g.clear[3 * 7 + 3], 0);
        assert_eq!(g.clear[2 * 7 + 2], 1);
        assert_eq!(g.clear[7 + 3], 2);
        assert_eq!(g.clear[0], 1);
        assert_eq!(g.clear[7 + 1], 2);
    }

    #[test]
    fn disc_collision_against_cells() {
        let g = column_grid(0.0, Vec2::default());
        // Centre at x = 0.5, column face at 0.7: touches when r ≥ 0.2.
        assert!(!g.disc_blocked(Vec2::new(0.5, 0.55), 0.19));
        assert!(g.disc_blocked(Vec2::new(0.5, 0.55), 0.2));
        // Near the grid edge counts as blocked (walls).
        assert!(g.disc_blocked(Vec2::new(0.1, 0.5), 0.15));
    }
}
