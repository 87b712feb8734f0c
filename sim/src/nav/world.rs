//! The navigation world: an optional rectangular arena (its four walls), static
//! obstacle shapes, optional moving obstacles, and an optional occupancy grid (a
//! ROS map). Collision means the robot's disc touches something: a wall, a shape
//! (distance from the centre `≤ r`), or a blocking grid cell.
//!
//! Moving obstacles are discs whose position is a deterministic function of the
//! episode time (ping-pong along a segment, or an orbit), so an episode replays
//! bit-identically. Every obstacle keeps a bounding circle next to it (`bounds`),
//! which the lidar and the collision check use to skip far shapes cheaply.

use super::geometry::{Shape, Vec2, ray_circle};
use super::grid::OccupancyGrid;
use std::sync::Arc;

/// The walls of an axis-aligned rectangular arena; the robot lives inside.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Arena {
    pub min: Vec2,
    pub max: Vec2,
}

/// How a moving obstacle moves (functions of the episode time `t`).
#[derive(Debug, Clone, PartialEq)]
pub enum Motion {
    /// Back and forth between `from` and `to` at `speed` m/s, starting at `from`.
    PingPong { from: Vec2, to: Vec2, speed: f64 },
    /// Around `center` on a circle of `radius`, at `angular_speed` rad/s from angle
    /// `phase`.
    Orbit { center: Vec2, radius: f64, angular_speed: f64, phase: f64 },
}

impl Motion {
    pub fn position(&self, t: f64) -> Vec2 {
        match self {
            Motion::PingPong { from, to, speed } => {
                let len = (*to - *from).norm();
                if len == 0.0 {
                    return *from;
                }
                let s = (speed * t).rem_euclid(2.0 * len);
                let u = if s <= len { s } else { 2.0 * len - s };
                *from + (*to - *from) * (u / len)
            }
            Motion::Orbit { center, radius, angular_speed, phase } => {
                *center + Vec2::from_angle(phase + angular_speed * t) * *radius
            }
        }
    }
}

/// A disc that moves.
#[derive(Debug, Clone, PartialEq)]
pub struct MovingObstacle {
    pub radius: f64,
    pub motion: Motion,
}

/// A bounding circle of one obstacle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bound {
    pub center: Vec2,
    pub radius: f64,
}

/// The world the robot moves in.
#[derive(Debug, Clone)]
pub struct World {
    arena: Option<Arena>,
    /// Static shapes first, then one circle per moving obstacle.
    shapes: Vec<Shape>,
    bounds: Vec<Bound>,
    n_static: usize,
    moving: Vec<MovingObstacle>,
    grid: Option<Arc<OccupancyGrid>>,
    time: f64,
    /// Boundary edges of every non-circle shape, for the lidar: `edge_spans[j]` is
    /// `(first, count, closed)` into `edges` for shape `j`. Closed outlines are
    /// counter-clockwise, so an edge whose outward normal faces away from the
    /// robot can be skipped (a ray entering a solid crosses a front-facing edge).
    edges: Vec<(Vec2, Vec2)>,
    edge_spans: Vec<(u32, u32, bool)>,
}

impl World {
    pub fn new(
        arena: Option<Arena>,
        statics: Vec<Shape>,
        moving: Vec<MovingObstacle>,
        grid: Option<Arc<OccupancyGrid>>,
    ) -> Self {
        let n_static = statics.len();
        let mut shapes = statics;
        for m in &moving {
            shapes.push(Shape::Circle { center: m.motion.position(0.0), radius: m.radius });
        }
        let bounds = shapes
            .iter()
            .map(|s| {
                let (center, radius) = s.bounding_circle();
                Bound { center, radius }
            })
            .collect();
        let mut edges = Vec::new();
        let mut edge_spans = Vec::with_capacity(shapes.len());
        for s in &shapes {
            let first = edges.len() as u32;
            let closed = match s {
                Shape::Circle { .. } => false,
                Shape::Segment { a, b } => {
                    edges.push((*a, *b));
                    false
                }
                Shape::Rect(r) => {
                    push_outline(&mut edges, &r.corners());
                    true
                }
                Shape::Polygon(p) => {
                    push_outline(&mut edges, &p.vertices);
                    true
                }
            };
            edge_spans.push((first, edges.len() as u32 - first, closed));
        }
        Self { arena, shapes, bounds, n_static, moving, grid, time: 0.0, edges, edge_spans }
    }

    /// The boundary edges of shape `j` and whether they form a closed
    /// counter-clockwise outline (empty for circles).
    #[inline]
    pub fn edges_of(&self, j: usize) -> (&[(Vec2, Vec2)], bool) {
        let (first, n, closed) = self.edge_spans[j];
        (&self.edges[first as usize..(first + n) as usize], closed)
    }

    pub fn arena(&self) -> Option<Arena> {
        self.arena
    }
    /// All obstacle shapes at the current time (static first, then moving).
    pub fn shapes(&self) -> &[Shape] {
        &self.shapes
    }
    pub fn bounds(&self) -> &[Bound] {
        &self.bounds
    }
    pub fn static_shapes(&self) -> &[Shape] {
        &self.shapes[..self.n_static]
    }
    pub fn moving(&self) -> &[MovingObstacle] {
        &self.moving
    }
    pub fn grid(&self) -> Option<&OccupancyGrid> {
        self.grid.as_deref()
    }
    pub fn time(&self) -> f64 {
        self.time
    }
    pub fn has_moving(&self) -> bool {
        !self.moving.is_empty()
    }

    /// Puts the moving obstacles where they are at episode time `t`.
    pub fn set_time(&mut self, t: f64) {
        self.time = t;
        for (k, m) in self.moving.iter().enumerate() {
            let c = m.motion.position(t);
            let idx = self.n_static + k;
            self.shapes[idx] = Shape::Circle { center: c, radius: m.radius };
            self.bounds[idx].center = c;
        }
    }

    /// The axis-aligned box that contains all free space (arena, else the grid's
    /// extent, else the obstacles').
    pub fn extent(&self) -> (Vec2, Vec2) {
        if let Some(a) = self.arena {
            return (a.min, a.max);
        }
        let mut lo = Vec2::new(f64::INFINITY, f64::INFINITY);
        let mut hi = Vec2::new(f64::NEG_INFINITY, f64::NEG_INFINITY);
        let mut grow = |p: Vec2| {
            lo = Vec2::new(lo.x.min(p.x), lo.y.min(p.y));
            hi = Vec2::new(hi.x.max(p.x), hi.y.max(p.y));
        };
        if let Some(g) = &self.grid {
            g.corners().into_iter().for_each(&mut grow);
        } else {
            for s in &self.shapes {
                let (a, b) = s.aabb();
                grow(a);
                grow(b);
            }
        }
        (lo, hi)
    }

    /// Whether a disc of radius `r` centred at `p` touches anything.
    pub fn disc_collides(&self, p: Vec2, r: f64) -> bool {
        if let Some(a) = self.arena
            && (p.x - r <= a.min.x || p.x + r >= a.max.x || p.y - r <= a.min.y || p.y + r >= a.max.y)
        {
            return true;
        }
        for (s, b) in self.shapes.iter().zip(&self.bounds) {
            let reach = b.radius + r;
            if (p - b.center).norm2() <= reach * reach && s.distance(p) <= r {
                return true;
            }
        }
        match &self.grid {
            Some(g) => g.disc_blocked(p, r),
            None => false,
        }
    }

    /// Exact range along the ray `o + t·d` (unit `d`), capped at `t_max`. This is
    /// the plain reference the fast `lidar::Lidar` is checked
    /// against; it tests every shape.
    pub fn ray_cast(&self, o: Vec2, d: Vec2, t_max: f64) -> f64 {
        let mut best = t_max;
        if let Some(a) = self.arena {
            for (p, dir, lo, hi) in [(o.x, d.x, a.min.x, a.max.x), (o.y, d.y, a.min.y, a.max.y)] {
                if dir > 0.0 {
                    best = best.min((hi - p) / dir);
                } else if dir < 0.0 {
                    best = best.min((lo - p) / dir);
                }
            }
            best = best.max(0.0);
        }
        for (s, b) in self.shapes.iter().zip(&self.bounds) {
            if ray_circle(o, d, b.center, b.radius).is_some_and(|t| t < best)
                && let Some(t) = s.ray_hit(o, d, best)
            {
                best = t;
            }
        }
        if let Some(g) = &self.grid {
            best = best.min(g.ray_cast(o, d, best));
        }
        best
    }
}

/// Appends the closed outline through `pts` as counter-clockwise edges.
fn push_outline(edges: &mut Vec<(Vec2, Vec2)>, pts: &[Vec2]) {
    let n = pts.len();
    let area2: f64 = (0..n).map(|i| pts[i].cross(pts[(i + 1) % n])).sum();
    for i in 0..n {
        let (a, b) = (pts[i], pts[(i + 1) % n]);
        edges.push(if area2 >= 0.0 { (a, b) } else { (b, a) });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nav::geometry::Rect;

    fn arena8() -> Option<Arena> {
        Some(Arena { min: Vec2::new(0.0, 0.0), max: Vec2::new(8.0, 8.0) })
    }

    #[test]
    fn disc_collision_with_walls_and_shapes() {
        let w = World::new(
            arena8(),
            vec![
                Shape::Circle { center: Vec2::new(4.0, 4.0), radius: 0.5 },
                Shape::Rect(Rect::new(Vec2::new(2.0, 6.0), Vec2::new(1.0, 0.4), 0.0)),
            ],
            vec![],
            None,
        );
        let r = 0.2;
        assert!(!w.disc_collides(Vec2::new(1.0, 1.0), r));
        assert!(w.disc_collides(Vec2::new(0.19, 1.0), r)); // wall x = 0
        assert!(w.disc_collides(Vec2::new(7.85, 1.0), r)); // wall x = 8
        assert!(!w.disc_collides(Vec2::new(4.71, 4.0), r)); // 0.01 clear of the circle
        assert!(w.disc_collides(Vec2::new(4.69, 4.0), r));
        assert!(w.disc_collides(Vec2::new(2.0, 6.0 - 0.2 - 0.199), r)); // under the rect
        assert!(!w.disc_collides(Vec2::new(2.0, 6.0 - 0.2 - 0.201), r));
    }

    #[test]
    fn moving_obstacles_follow_their_motion() {
        let m = MovingObstacle {
            radius: 0.3,
            motion: Motion::PingPong { from: Vec2::new(1.0, 1.0), to: Vec2::new(3.0, 1.0), speed: 0.5 },
        };
        let mut w = World::new(arena8(), vec![], vec![m], None);
        assert!(w.disc_collides(Vec2::new(1.0, 1.4), 0.2));
        w.set_time(2.0); // 1 m along
        assert!(!w.disc_collides(Vec2::new(1.0, 1.4), 0.2));
        assert!(w.disc_collides(Vec2::new(2.0, 1.4), 0.2));
        w.set_time(6.0); // there (4 s) and 1 m back
        assert!(w.disc_collides(Vec2::new(2.0, 1.4), 0.2));
        let o = Motion::Orbit { center: Vec2::new(4.0, 4.0), radius: 1.0, angular_speed: 0.5, phase: 0.0 };
        let p = o.position(std::f64::consts::PI);
        assert!((p - Vec2::new(4.0, 5.0)).norm() < 1e-12);
    }

    #[test]
    fn reference_ray_cast_sees_walls_and_shapes() {
        let w = World::new(
            arena8(),
            vec![Shape::Circle { center: Vec2::new(6.0, 2.0), radius: 0.5 }],
            vec![],
            None,
        );
        let o = Vec2::new(2.0, 2.0);
        assert!((w.ray_cast(o, Vec2::new(1.0, 0.0), 10.0) - 3.5).abs() < 1e-12);
        assert!((w.ray_cast(o, Vec2::new(-1.0, 0.0), 10.0) - 2.0).abs() < 1e-12);
        assert!((w.ray_cast(o, Vec2::new(0.0, 1.0), 10.0) - 6.0).abs() < 1e-12);
        assert_eq!(w.ray_cast(o, Vec2::new(0.0, 1.0), 3.0), 3.0);
    }
}
