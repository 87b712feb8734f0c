//! Planar geometry of the navigation world: points, and the solid shapes obstacles
//! are made of (circle, segment, rotated rectangle, polygon), with the two queries
//! the simulator needs — exact ray intersection (the lidar) and point-to-shape
//! distance (disc collision: a robot of radius `r` touches a shape when the
//! distance from its centre is `≤ r`).
//!
//! Everything is `f64`: the lidar's hot loop is scalar, where `f64` costs the same as
//! `f32`, and exact answers keep the analytic tests tight. Rays are given by an
//! origin and a *unit* direction; distances along them are metres.

use serde::{Deserialize, Serialize};
use std::f64::consts::{FRAC_PI_2, PI};
use std::ops::{Add, Mul, Neg, Sub};

/// A point or vector in the plane (metres).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Vec2 {
    pub x: f64,
    pub y: f64,
}

impl Vec2 {
    pub const fn new(x: f64, y: f64) -> Self {
        Self { x, y }
    }
    pub fn dot(self, o: Vec2) -> f64 {
        self.x * o.x + self.y * o.y
    }
    /// The z component of the 3-D cross product.
    pub fn cross(self, o: Vec2) -> f64 {
        self.x * o.y - self.y * o.x
    }
    pub fn norm2(self) -> f64 {
        self.dot(self)
    }
    pub fn norm(self) -> f64 {
        self.norm2().sqrt()
    }
    /// The unit vector at angle `a` (radians, counter-clockwise from +x).
    pub fn from_angle(a: f64) -> Self {
        let (s, c) = sin_cos(a);
        Self { x: c, y: s }
    }
    /// Rotates by the angle whose cosine and sine are `c`, `s`.
    pub fn rotate_cs(self, c: f64, s: f64) -> Self {
        Self { x: c * self.x - s * self.y, y: s * self.x + c * self.y }
    }
}

impl Add for Vec2 {
    type Output = Vec2;
    fn add(self, o: Vec2) -> Vec2 {
        Vec2::new(self.x + o.x, self.y + o.y)
    }
}
impl Sub for Vec2 {
    type Output = Vec2;
    fn sub(self, o: Vec2) -> Vec2 {
        Vec2::new(self.x - o.x, self.y - o.y)
    }
}
impl Mul<f64> for Vec2 {
    type Output = Vec2;
    fn mul(self, k: f64) -> Vec2 {
        Vec2::new(self.x * k, self.y * k)
    }
}
impl Neg for Vec2 {
    type Output = Vec2;
    fn neg(self) -> Vec2 {
        Vec2::new(-self.x, -self.y)
    }
}

/// `(sin a, cos a)` from the pure-Rust `libm` port of musl, not the platform C
/// library, so every machine computes the same bits (episodes replay identically
/// across platforms). All trigonometry that feeds the simulation goes through
/// [`sin_cos`] and [`atan2`].
#[inline]
pub fn sin_cos(a: f64) -> (f64, f64) {
    libm::sincos(a)
}

/// `atan2(y, x)` from `libm` (see [`sin_cos`]).
#[inline]
pub fn atan2(y: f64, x: f64) -> f64 {
    libm::atan2(y, x)
}

/// Wraps an angle into `(−π, π]`.
pub fn wrap_angle(a: f64) -> f64 {
    let mut w = (a + PI).rem_euclid(2.0 * PI) - PI;
    if w <= -PI {
        w += 2.0 * PI;
    }
    w
}

/// Largest error of [`fast_atan2`] in radians (checked by a test over a dense sweep).
pub const FAST_ATAN2_MAX_ERR: f64 = 2e-5;

/// `atan2(y, x)` to within [`FAST_ATAN2_MAX_ERR`] radians, several times cheaper
/// than `f64::atan2`. The lidar uses it only to choose *which* beams to test against
/// an obstacle (with a safety margin), never for a range value, so readings stay
/// exact.
#[inline]
pub fn fast_atan2(y: f64, x: f64) -> f64 {
    // Written as selects rather than early returns, so it compiles without
    // branches: the quadrant of an obstacle seen from a turning robot is
    // unpredictable, and a mispredicted branch costs more than the arithmetic.
    let ax = x.abs();
    let ay = y.abs();
    let (mn, mx) = if ax < ay { (ax, ay) } else { (ay, ax) };
    let z = mn / mx;
    let z = if mx > 0.0 { z } else { 0.0 };
    let z2 = z * z;
    // Minimax polynomial for atan on [0, 1] (max error ≈ 1e-5 rad).
    let r =
        z * (0.999_866_0 + z2 * (-0.330_299_5 + z2 * (0.180_141_0 + z2 * (-0.085_133_0 + z2 * 0.020_835_1))));
    let r = if ay > ax { FRAC_PI_2 - r } else { r };
    let r = if x < 0.0 { PI - r } else { r };
    if y < 0.0 { -r } else { r }
}

/// `⌊x⌋` for |x| < 2⁶², without a libm call (baseline x86-64 has no `roundsd`).
#[inline]
pub fn floor_i64(x: f64) -> i64 {
    let i = x as i64;
    if (i as f64) > x { i - 1 } else { i }
}

/// `⌈x⌉` for |x| < 2⁶².
#[inline]
pub fn ceil_i64(x: f64) -> i64 {
    let i = x as i64;
    if (i as f64) < x { i + 1 } else { i }
}

/// A rectangle of any orientation, stored with its local axes precomputed.
#[derive(Debug, Clone, PartialEq)]
pub struct Rect {
    pub center: Vec2,
    /// Half width (along the local x axis) and half height.
    pub half: Vec2,
    /// Orientation in radians (counter-clockwise).
    pub angle: f64,
    cos: f64,
    sin: f64,
}

impl Rect {
    pub fn new(center: Vec2, size: Vec2, angle: f64) -> Self {
        let (sin, cos) = sin_cos(angle);
        Self { center, half: size * 0.5, angle, cos, sin }
    }
    /// `p` in the rectangle's frame.
    fn to_local(&self, p: Vec2) -> Vec2 {
        p.rotate_cs(self.cos, -self.sin)
    }
    /// The four corners, counter-clockwise.
    pub fn corners(&self) -> [Vec2; 4] {
        let h = self.half;
        [Vec2::new(-h.x, -h.y), Vec2::new(h.x, -h.y), Vec2::new(h.x, h.y), Vec2::new(-h.x, h.y)]
            .map(|c| self.center + c.rotate_cs(self.cos, self.sin))
    }
}

/// A simple (non-self-intersecting) filled polygon, convex or not.
#[derive(Debug, Clone, PartialEq)]
pub struct Polygon {
    pub vertices: Vec<Vec2>,
}

/// A solid obstacle shape.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// A filled disc.
    Circle { center: Vec2, radius: f64 },
    /// A thin wall between two points.
    Segment { a: Vec2, b: Vec2 },
    /// A filled rectangle of any orientation.
    Rect(Rect),
    /// A filled polygon.
    Polygon(Polygon),
}

/// Smallest `t ≥ 0` at which the ray `o + t·d` crosses segment `ab`, if any.
#[inline]
pub fn ray_segment(o: Vec2, d: Vec2, a: Vec2, b: Vec2) -> Option<f64> {
    let e = b - a;
    let denom = d.cross(e);
    let ao = a - o;
    if denom.abs() < 1e-15 {
        // Parallel: a hit only when collinear; then the nearer endpoint ahead.
        if ao.cross(d).abs() > 1e-12 {
            return None;
        }
        let (ta, tb) = (ao.dot(d), (b - o).dot(d));
        if ta.min(tb) <= 0.0 && ta.max(tb) >= 0.0 {
            return Some(0.0);
        }
        let t = ta.min(tb);
        return if t >= 0.0 { Some(t) } else { None };
    }
    let t = ao.cross(e) / denom;
    let u = ao.cross(d) / denom;
    if t >= 0.0 && (0.0..=1.0).contains(&u) { Some(t) } else { None }
}

/// Distance from `p` to segment `ab`.
#[inline]
pub fn point_segment_distance(p: Vec2, a: Vec2, b: Vec2) -> f64 {
    let e = b - a;
    let l2 = e.norm2();
    let t = if l2 > 0.0 { ((p - a).dot(e) / l2).clamp(0.0, 1.0) } else { 0.0 };
    (p - (a + e * t)).norm()
}

/// Smallest `t ≥ 0` at which the ray hits the filled disc (0 when `o` is inside).
#[inline]
pub fn ray_circle(o: Vec2, d: Vec2, c: Vec2, r: f64) -> Option<f64> {
    let oc = c - o;
    let c2 = oc.norm2() - r * r;
    if c2 <= 0.0 {
        return Some(0.0);
    }
    let proj = oc.dot(d);
    if proj <= 0.0 {
        return None;
    }
    let disc = proj * proj - c2;
    if disc < 0.0 { None } else { Some(proj - disc.sqrt()) }
}

impl Polygon {
    /// Even–odd point-in-polygon test.
    pub fn contains(&self, p: Vec2) -> bool {
        let v = &self.vertices;
        let mut inside = false;
        let mut j = v.len() - 1;
        for i in 0..v.len() {
            let (a, b) = (v[i], v[j]);
            if (a.y > p.y) != (b.y > p.y) && p.x < (b.x - a.x) * (p.y - a.y) / (b.y - a.y) + a.x {
                inside = !inside;
            }
            j = i;
        }
        inside
    }

    fn edges(&self) -> impl Iterator<Item = (Vec2, Vec2)> + '_ {
        let n = self.vertices.len();
        (0..n).map(move |i| (self.vertices[i], self.vertices[(i + 1) % n]))
    }
}

impl Shape {
    /// Smallest `t` in `[0, t_max)` at which the ray `o + t·d` (unit `d`) meets the
    /// shape; 0 when `o` is inside a filled shape.
    #[inline]
    pub fn ray_hit(&self, o: Vec2, d: Vec2, t_max: f64) -> Option<f64> {
        let t = match self {
            Shape::Circle { center, radius } => ray_circle(o, d, *center, *radius),
            Shape::Segment { a, b } => ray_segment(o, d, *a, *b),
            Shape::Rect(r) => {
                // Slab method in the rectangle's frame.
                let lo = r.to_local(o - r.center);
                let ld = r.to_local(d);
                let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
                for (p, dir, h) in [(lo.x, ld.x, r.half.x), (lo.y, ld.y, r.half.y)] {
                    if dir.abs() < 1e-15 {
                        if p.abs() > h {
                            return None;
                        }
                    } else {
                        let inv = 1.0 / dir;
                        let (mut a, mut b) = ((-h - p) * inv, (h - p) * inv);
                        if a > b {
                            std::mem::swap(&mut a, &mut b);
                        }
                        t0 = t0.max(a);
                        t1 = t1.min(b);
                        if t0 > t1 {
                            return None;
                        }
                    }
                }
                Some(t0)
            }
            Shape::Polygon(poly) => {
                if poly.contains(o) {
                    Some(0.0)
                } else {
                    poly.edges().filter_map(|(a, b)| ray_segment(o, d, a, b)).reduce(f64::min)
                }
            }
        };
        t.filter(|t| *t < t_max)
    }

    /// Distance from `p` to the shape (0 inside a filled shape).
    pub fn distance(&self, p: Vec2) -> f64 {
        match self {
            Shape::Circle { center, radius } => ((p - *center).norm() - radius).max(0.0),
            Shape::Segment { a, b } => point_segment_distance(p, *a, *b),
            Shape::Rect(r) => {
                let q = r.to_local(p - r.center);
                let dx = (q.x.abs() - r.half.x).max(0.0);
                let dy = (q.y.abs() - r.half.y).max(0.0);
                (dx * dx + dy * dy).sqrt()
            }
            Shape::Polygon(poly) => {
                if poly.contains(p) {
                    0.0
                } else {
                    poly.edges().map(|(a, b)| point_segment_distance(p, a, b)).fold(f64::INFINITY, f64::min)
                }
            }
        }
    }

    /// A circle that contains the whole shape (used to cull lidar beams and
    /// collision checks). Exact for circles.
    pub fn bounding_circle(&self) -> (Vec2, f64) {
        match self {
            Shape::Circle { center, radius } => (*center, *radius),
            Shape::Segment { a, b } => ((*a + *b) * 0.5, (*b - *a).norm() * 0.5),
            Shape::Rect(r) => (r.center, r.half.norm()),
            Shape::Polygon(poly) => {
                // Centre of the bounding box, radius to the farthest vertex.
                let (lo, hi) = points_aabb(&poly.vertices);
                let c = (lo + hi) * 0.5;
                let r = poly.vertices.iter().map(|v| (*v - c).norm()).fold(0.0, f64::max);
                (c, r)
            }
        }
    }

    /// Axis-aligned bounding box `(min, max)`.
    pub fn aabb(&self) -> (Vec2, Vec2) {
        match self {
            Shape::Circle { center, radius } => {
                (*center - Vec2::new(*radius, *radius), *center + Vec2::new(*radius, *radius))
            }
            Shape::Segment { a, b } => points_aabb(&[*a, *b]),
            Shape::Rect(r) => points_aabb(&r.corners()),
            Shape::Polygon(p) => points_aabb(&p.vertices),
        }
    }
}

fn points_aabb(ps: &[Vec2]) -> (Vec2, Vec2) {
    let mut lo = Vec2::new(f64::INFINITY, f64::INFINITY);
    let mut hi = Vec2::new(f64::NEG_INFINITY, f64::NEG_INFINITY);
    for p in ps {
        lo = Vec2::new(lo.x.min(p.x), lo.y.min(p.y));
        hi = Vec2::new(hi.x.max(p.x), hi.y.max(p.y));
    }
    (lo, hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    const X: Vec2 = Vec2::new(1.0, 0.0);

    #[test]
    fn fast_atan2_error_is_bounded() {
        let mut worst = 0.0f64;
        for i in 0..200_000 {
            let a = -PI + 2.0 * PI * (i as f64 + 0.5) / 200_000.0;
            for r in [1e-3, 1.0, 37.0] {
                let (y, x) = (r * a.sin(), r * a.cos());
                let e = wrap_angle(fast_atan2(y, x) - y.atan2(x)).abs();
                worst = worst.max(e);
            }
        }
        assert!(worst < FAST_ATAN2_MAX_ERR, "worst error {worst}");
    }

    #[test]
    fn ray_circle_matches_analytic() {
        // Ray along +x from the origin, circle at (5, 0) radius 1: hit at 4.
        let c = Shape::Circle { center: Vec2::new(5.0, 0.0), radius: 1.0 };
        assert!((c.ray_hit(Vec2::default(), X, 10.0).unwrap() - 4.0).abs() < 1e-12);
        // Offset by y = 0.6: chord at x = 5 − sqrt(1 − 0.36) = 4.2.
        let c2 = Shape::Circle { center: Vec2::new(5.0, 0.6), radius: 1.0 };
        assert!((c2.ray_hit(Vec2::default(), X, 10.0).unwrap() - 4.2).abs() < 1e-12);
        // Missing, behind, beyond t_max, and from inside.
        let c3 = Shape::Circle { center: Vec2::new(5.0, 1.01), radius: 1.0 };
        assert_eq!(c3.ray_hit(Vec2::default(), X, 10.0), None);
        assert_eq!(c.ray_hit(Vec2::default(), -X, 10.0), None);
        assert_eq!(c.ray_hit(Vec2::default(), X, 3.9), None);
        assert_eq!(c.ray_hit(Vec2::new(5.2, 0.0), X, 10.0), Some(0.0));
        // A diagonal ray: circle at (3, 3) r = 1 → hit at 3√2 − 1.
        let c4 = Shape::Circle { center: Vec2::new(3.0, 3.0), radius: 1.0 };
        let d = Vec2::from_angle(PI / 4.0);
        assert!((c4.ray_hit(Vec2::default(), d, 10.0).unwrap() - (18f64.sqrt() - 1.0)).abs() < 1e-12);
    }

    #[test]
    fn ray_segment_matches_analytic() {
        let s = Shape::Segment { a: Vec2::new(2.0, -1.0), b: Vec2::new(2.0, 1.0) };
        assert!((s.ray_hit(Vec2::default(), X, 10.0).unwrap() - 2.0).abs() < 1e-12);
        // At 30°, the wall x = 2 is hit at 2 / cos 30°, y = 2 tan 30° ≈ 1.15 > 1: miss.
        assert_eq!(s.ray_hit(Vec2::default(), Vec2::from_angle(PI / 6.0), 10.0), None);
        // At 20°, hit at 2 / cos 20°.
        let t = s.ray_hit(Vec2::default(), Vec2::from_angle(20f64.to_radians()), 10.0).unwrap();
        assert!((t - 2.0 / 20f64.to_radians().cos()).abs() < 1e-12);
        // Collinear segment ahead: nearer endpoint.
        let c = Shape::Segment { a: Vec2::new(3.0, 0.0), b: Vec2::new(5.0, 0.0) };
        assert!((c.ray_hit(Vec2::default(), X, 10.0).unwrap() - 3.0).abs() < 1e-12);
    }

    #[test]
    fn ray_rect_and_polygon_match_analytic() {
        // Square of side 2 centred at (4, 0), rotated 45°: its left corner is at
        // x = 4 − √2.
        let r = Shape::Rect(Rect::new(Vec2::new(4.0, 0.0), Vec2::new(2.0, 2.0), PI / 4.0));
        assert!((r.ray_hit(Vec2::default(), X, 10.0).unwrap() - (4.0 - 2f64.sqrt())).abs() < 1e-12);
        let axis = Shape::Rect(Rect::new(Vec2::new(4.0, 0.0), Vec2::new(2.0, 1.0), 0.0));
        assert!((axis.ray_hit(Vec2::default(), X, 10.0).unwrap() - 3.0).abs() < 1e-12);
        assert!((axis.ray_hit(Vec2::new(0.0, 0.4), X, 10.0).unwrap() - 3.0).abs() < 1e-12);
        assert_eq!(axis.ray_hit(Vec2::new(0.0, 0.6), X, 10.0), None);
        assert_eq!(axis.ray_hit(Vec2::new(0.0, 0.6), Vec2::new(0.0, 1.0), 10.0), None);
        assert_eq!(axis.ray_hit(Vec2::new(4.0, 0.0), X, 10.0), Some(0.0));
        // Triangle (3,−1) (5,−1) (3,2): the ray along +x enters at x = 3.
        let tri = Shape::Polygon(Polygon {
            vertices: vec![Vec2::new(3.0, -1.0), Vec2::new(5.0, -1.0), Vec2::new(3.0, 2.0)],
        });
        assert!((tri.ray_hit(Vec2::default(), X, 10.0).unwrap() - 3.0).abs() < 1e-12);
        // From the right side, along −x at y = 0: the hypotenuse x = 5 − 2(y + 1)/3.
        let t = tri.ray_hit(Vec2::new(10.0, 0.0), -X, 20.0).unwrap();
        assert!((t - (10.0 - (5.0 - 2.0 / 3.0))).abs() < 1e-12);
    }

    #[test]
    fn distances_match_analytic() {
        let c = Shape::Circle { center: Vec2::new(0.0, 0.0), radius: 1.0 };
        assert!((c.distance(Vec2::new(3.0, 4.0)) - 4.0).abs() < 1e-12);
        let r = Shape::Rect(Rect::new(Vec2::new(0.0, 0.0), Vec2::new(2.0, 2.0), 0.0));
        assert!((r.distance(Vec2::new(4.0, 5.0)) - 5.0).abs() < 1e-12);
        assert_eq!(r.distance(Vec2::new(0.5, 0.5)), 0.0);
        let s = Shape::Segment { a: Vec2::new(0.0, 0.0), b: Vec2::new(2.0, 0.0) };
        assert!((s.distance(Vec2::new(1.0, 0.3)) - 0.3).abs() < 1e-12);
        assert!((s.distance(Vec2::new(3.0, 0.0)) - 1.0).abs() < 1e-12);
        let sq = Shape::Polygon(Polygon {
            vertices: vec![
                Vec2::new(0.0, 0.0),
                Vec2::new(1.0, 0.0),
                Vec2::new(1.0, 1.0),
                Vec2::new(0.0, 1.0),
            ],
        });
        assert_eq!(sq.distance(Vec2::new(0.5, 0.5)), 0.0);
        assert!((sq.distance(Vec2::new(0.5, 1.25)) - 0.25).abs() < 1e-12);
    }

    #[test]
    fn bounding_circles_contain_shapes() {
        let shapes = [
            Shape::Rect(Rect::new(Vec2::new(1.0, 2.0), Vec2::new(1.0, 3.0), 0.3)),
            Shape::Segment { a: Vec2::new(-1.0, 0.0), b: Vec2::new(2.0, 2.0) },
            Shape::Polygon(Polygon {
                vertices: vec![Vec2::new(0.0, 0.0), Vec2::new(3.0, 0.0), Vec2::new(0.0, 1.0)],
            }),
        ];
        for s in &shapes {
            let (c, r) = s.bounding_circle();
            let (lo, hi) = s.aabb();
            for i in 0..=20 {
                for j in 0..=20 {
                    let p = Vec2::new(
                        lo.x + (hi.x - lo.x) * i as f64 / 20.0,
                        lo.y + (hi.y - lo.y) * j as f64 / 20.0,
                    );
                    if s.distance(p) == 0.0 {
                        assert!((p - c).norm() <= r + 1e-12);
                    }
                }
            }
        }
    }

    #[test]
    fn wrap_angle_range() {
        assert_eq!(wrap_angle(PI), PI);
        assert_eq!(wrap_angle(-PI), PI);
        assert!((wrap_angle(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
    }
}
