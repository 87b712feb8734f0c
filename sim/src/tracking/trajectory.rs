//! Reference trajectories for the tracking task: a circle (the paper's §6
//! experiment), a straight line and a figure-eight.
//!
//! A trajectory is a curve parameterised by time: [`Trajectory::at`] gives the
//! reference point at time `t` (position, heading, speed, yaw rate, curvature,
//! tangential acceleration), which is what a trajectory-tracking controller chases.
//! [`Trajectory::closest`] gives the closest point of the whole path to a position
//! (the path-following error, e.g. the paper's "radius error" on the circle).

use super::error::{TrackingError, finite, positive};
use serde::{Deserialize, Serialize};
use std::f64::consts::{FRAC_PI_2, PI, TAU};

/// A reference trajectory (TOML: `kind = "circle" | "line" | "figure_eight"`; a
/// field left out takes the default written next to it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Trajectory {
    /// Circle of `radius` around `center`, run at constant `speed`; the reference
    /// starts at polar angle `start_angle` and runs counter-clockwise unless `clockwise`.
    /// Defaults: centre (0, 0), radius 2 m, 0.5 m/s, start −π/2 (the bottom), CCW.
    Circle {
        #[serde(default)]
        center: [f64; 2],
        #[serde(default = "default_radius")]
        radius: f64,
        #[serde(default = "default_speed")]
        speed: f64,
        #[serde(default = "default_start_angle")]
        start_angle: f64,
        #[serde(default)]
        clockwise: bool,
    },
    /// Straight line from `start` with `heading`, at constant `speed`.
    /// Defaults: from (0, 0) along +x at 0.5 m/s.
    Line {
        #[serde(default)]
        start: [f64; 2],
        #[serde(default)]
        heading: f64,
        #[serde(default = "default_speed")]
        speed: f64,
    },
    /// Lemniscate of Gerono `x = c_x + A sin ωt`, `y = c_y + (A/2) sin 2ωt`,
    /// `A = size`, `ω = 2π / period`; speed varies along it.
    /// Defaults: centre (0, 0), size 2 m, period 40 s (peak speed ≈ 0.44 m/s).
    FigureEight {
        #[serde(default)]
        center: [f64; 2],
        #[serde(default = "default_radius")]
        size: f64,
        #[serde(default = "default_period")]
        period: f64,
    },
}

fn default_radius() -> f64 {
    2.0
}
fn default_speed() -> f64 {
    0.5
}
fn default_start_angle() -> f64 {
    -FRAC_PI_2
}
fn default_period() -> f64 {
    40.0
}

impl Default for Trajectory {
    /// The paper's experiment: a circle, here of radius 2 m at 0.5 m/s (one lap
    /// ≈ 25 s), starting at the bottom and running counter-clockwise.
    fn default() -> Self {
        Trajectory::Circle {
            center: [0.0, 0.0],
            radius: 2.0,
            speed: 0.5,
            start_angle: -FRAC_PI_2,
            clockwise: false,
        }
    }
}

/// The reference at one time.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TrajectoryPoint {
    pub t: f64,
    pub x: f64,
    pub y: f64,
    /// Direction of motion \[rad\].
    pub heading: f64,
    /// Speed along the path \[m/s\] (≥ 0).
    pub speed: f64,
    /// Heading rate = curvature · speed \[rad/s\].
    pub yaw_rate: f64,
    /// Signed curvature \[1/m\], positive turning left.
    pub curvature: f64,
    /// Tangential acceleration, d(speed)/dt \[m/s²\].
    pub accel: f64,
}

/// The closest path point to a query position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClosestPoint {
    /// The path point (its `t` is the time the reference passes there, modulo a period).
    pub point: TrajectoryPoint,
    /// Distance from the query position \[m\].
    pub distance: f64,
    /// Signed distance: positive when the query lies left of the path direction.
    pub signed_distance: f64,
}

impl Trajectory {
    pub fn validate(&self, prefix: &str) -> Result<(), TrackingError> {
        match self {
            Trajectory::Circle { center, radius, speed, start_angle, .. } => {
                finite(&format!("{prefix}.center[0]"), center[0])?;
                finite(&format!("{prefix}.center[1]"), center[1])?;
                positive(&format!("{prefix}.radius"), *radius)?;
                positive(&format!("{prefix}.speed"), *speed)?;
                finite(&format!("{prefix}.start_angle"), *start_angle)
            }
            Trajectory::Line { start, heading, speed } => {
                finite(&format!("{prefix}.start[0]"), start[0])?;
                finite(&format!("{prefix}.start[1]"), start[1])?;
                finite(&format!("{prefix}.heading"), *heading)?;
                positive(&format!("{prefix}.speed"), *speed)
            }
            Trajectory::FigureEight { center, size, period } => {
                finite(&format!("{prefix}.center[0]"), center[0])?;
                finite(&format!("{prefix}.center[1]"), center[1])?;
                positive(&format!("{prefix}.size"), *size)?;
                positive(&format!("{prefix}.period"), *period)
            }
        }
    }

    /// The reference point at time `t`.
    pub fn at(&self, t: f64) -> TrajectoryPoint {
        match *self {
            Trajectory::Circle { center, radius, speed, start_angle, clockwise } => {
                let dir = if clockwise { -1.0 } else { 1.0 };
                let angle = start_angle + dir * speed / radius * t;
                let (s, c) = angle.sin_cos();
                TrajectoryPoint {
                    t,
                    x: center[0] + radius * c,
                    y: center[1] + radius * s,
                    heading: angle + dir * FRAC_PI_2,
                    speed,
                    yaw_rate: dir * speed / radius,
                    curvature: dir / radius,
                    accel: 0.0,
                }
            }
            Trajectory::Line { start, heading, speed } => {
                let (s, c) = heading.sin_cos();
                TrajectoryPoint {
                    t,
                    x: start[0] + speed * t * c,
                    y: start[1] + speed * t * s,
                    heading,
                    speed,
                    yaw_rate: 0.0,
                    curvature: 0.0,
                    accel: 0.0,
                }
            }
            Trajectory::FigureEight { center, size, period } => {
                let w = TAU / period;
                let (s1, c1) = (w * t).sin_cos();
                let (s2, c2) = (2.0 * w * t).sin_cos();
                let (dx, dy) = (size * w * c1, size * w * c2);
                let (ddx, ddy) = (-size * w * w * s1, -2.0 * size * w * w * s2);
                // The speed never vanishes: |v|² = A²ω²(cos²ωt + cos²2ωt) > 0.
                let speed = dx.hypot(dy);
                let curvature = (dx * ddy - dy * ddx) / (speed * speed * speed);
                TrajectoryPoint {
                    t,
                    x: center[0] + size * s1,
                    y: center[1] + 0.5 * size * s2,
                    heading: dy.atan2(dx),
                    speed,
                    yaw_rate: curvature * speed,
                    curvature,
                    accel: (dx * ddx + dy * ddy) / speed,
                }
            }
        }
    }

    /// The closest point of the path to `(x, y)`: analytic for the circle and the
    /// line (the whole infinite line, both directions), numeric for the figure-eight
    /// (a 512-sample scan of one period refined by golden-section search).
    pub fn closest(&self, x: f64, y: f64) -> ClosestPoint {
        let point = match *self {
            Trajectory::Circle { center, radius, speed, start_angle, clockwise } => {
                let (dx, dy) = (x - center[0], y - center[1]);
                // At the centre every point is closest; take angle 0.
                let angle = if dx == 0.0 && dy == 0.0 { 0.0 } else { dy.atan2(dx) };
                let dir = if clockwise { -1.0 } else { 1.0 };
                let t = (dir * (angle - start_angle)).rem_euclid(TAU) * radius / speed;
                self.at(t)
            }
            Trajectory::Line { start, heading, speed } => {
                let (s, c) = heading.sin_cos();
                let along = (x - start[0]) * c + (y - start[1]) * s;
                self.at(along / speed)
            }
            Trajectory::FigureEight { period, .. } => {
                let d2 = |t: f64| {
                    let p = self.at(t);
                    (p.x - x).powi(2) + (p.y - y).powi(2)
                };
                const N: usize = 512;
                let step = period / N as f64;
                let best = (0..N).map(|i| i as f64 * step).fold((0.0, f64::INFINITY), |(bt, bd), t| {
                    let d = d2(t);
                    if d < bd { (t, d) } else { (bt, bd) }
                });
                // Golden-section search on [t* − step, t* + step].
                let (mut a, mut b) = (best.0 - step, best.0 + step);
                let g = 0.5 * (5f64.sqrt() - 1.0);
                for _ in 0..60 {
                    let (c, d) = (b - g * (b - a), a + g * (b - a));
                    if d2(c) < d2(d) { b = d } else { a = c }
                }
                self.at((0.5 * (a + b)).rem_euclid(period))
            }
        };
        let (ex, ey) = (x - point.x, y - point.y);
        let (s, c) = point.heading.sin_cos();
        ClosestPoint { point, distance: ex.hypot(ey), signed_distance: c * ey - s * ex }
    }
}

/// Wraps an angle to `(−π, π]`.
#[inline]
pub fn wrap_angle(a: f64) -> f64 {
    let w = (a + PI).rem_euclid(TAU) - PI;
    if w == -PI { PI } else { w }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Checks `at` against finite differences of the position: heading, speed,
    /// yaw rate and curvature must be the curve's own.
    fn check_derivatives(tr: &Trajectory, ts: &[f64]) {
        let h = 1e-5;
        for &t in ts {
            let (p0, pm, pp) = (tr.at(t), tr.at(t - h), tr.at(t + h));
            let (vx, vy) = ((pp.x - pm.x) / (2.0 * h), (pp.y - pm.y) / (2.0 * h));
            assert!((vx.hypot(vy) - p0.speed).abs() < 1e-6, "{tr:?} t={t}: speed");
            assert!(wrap_angle(vy.atan2(vx) - p0.heading).abs() < 1e-6, "{tr:?} t={t}: heading");
            let yaw = wrap_angle(pp.heading - pm.heading) / (2.0 * h);
            assert!((yaw - p0.yaw_rate).abs() < 1e-5, "{tr:?} t={t}: yaw rate {yaw} vs {}", p0.yaw_rate);
            assert!((p0.curvature * p0.speed - p0.yaw_rate).abs() < 1e-12);
            let acc = (pp.speed - pm.speed) / (2.0 * h);
            assert!((acc - p0.accel).abs() < 1e-5, "{tr:?} t={t}: accel");
        }
    }

    #[test]
    fn circle_geometry() {
        let tr = Trajectory::default();
        let p = tr.at(0.0);
        assert!((p.x - 0.0).abs() < 1e-12 && (p.y + 2.0).abs() < 1e-12 && p.heading.abs() < 1e-12);
        assert_eq!((p.curvature, p.yaw_rate, p.speed), (0.5, 0.25, 0.5));
        // A quarter lap (π R / 2 / U = 2π s) later the reference is at (2, 0) heading +y.
        let q = tr.at(PI * 2.0 / 2.0 / 0.5);
        assert!((q.x - 2.0).abs() < 1e-12 && q.y.abs() < 1e-12 && (q.heading - FRAC_PI_2).abs() < 1e-12);
        for p in [tr.at(1.0), tr.at(17.3)] {
            assert!((p.x.hypot(p.y) - 2.0).abs() < 1e-12);
        }
        check_derivatives(&tr, &[0.0, 3.0, 11.0]);
        let cw = Trajectory::Circle {
            center: [1.0, -1.0],
            radius: 3.0,
            speed: 1.2,
            start_angle: 0.4,
            clockwise: true,
        };
        assert_eq!(cw.at(0.0).curvature, -1.0 / 3.0);
        check_derivatives(&cw, &[0.5, 7.0]);
    }

    #[test]
    fn line_and_figure_eight_geometry() {
        let line = Trajectory::Line { start: [1.0, 2.0], heading: 0.3, speed: 0.8 };
        let p = line.at(5.0);
        assert!(
            (p.x - (1.0 + 4.0 * 0.3f64.cos())).abs() < 1e-12
                && (p.y - (2.0 + 4.0 * 0.3f64.sin())).abs() < 1e-12
        );
        check_derivatives(&line, &[0.0, 2.0]);
        let fig = Trajectory::FigureEight { center: [0.0, 0.0], size: 2.0, period: 40.0 };
        // Passes through the centre twice per period, at t = 0 and T/2, heading 45° and 135°.
        let (a, b) = (fig.at(0.0), fig.at(20.0));
        assert!(a.x.abs() < 1e-12 && a.y.abs() < 1e-12 && (a.heading - PI / 4.0).abs() < 1e-12);
        assert!(
            b.x.abs() < 1e-12 && b.y.abs() < 1e-12 && (wrap_angle(b.heading - 3.0 * PI / 4.0)).abs() < 1e-12
        );
        assert!(a.curvature.abs() < 1e-12, "inflection at the crossing");
        // The lobes turn opposite ways.
        assert!(fig.at(10.0).curvature < 0.0 && fig.at(30.0).curvature > 0.0);
        check_derivatives(&fig, &[0.3, 7.0, 13.0, 29.0]);
    }

    #[test]
    fn closest_point() {
        let tr = Trajectory::default();
        let c = tr.closest(0.0, 3.0); // outside, above the centre: top of the circle
        assert!((c.distance - 1.0).abs() < 1e-12 && (c.point.y - 2.0).abs() < 1e-12);
        assert!((c.signed_distance + 1.0).abs() < 1e-12, "outside a CCW circle is to the right");
        let i = tr.closest(1.5, 0.0);
        assert!((i.signed_distance - 0.5).abs() < 1e-12 && (i.point.x - 2.0).abs() < 1e-12);
        assert!((tr.at(i.point.t).x - 2.0).abs() < 1e-12, "t of the closest point is consistent");
        let line = Trajectory::Line { start: [0.0, 0.0], heading: 0.0, speed: 1.0 };
        let l = line.closest(-3.0, -0.25);
        assert!((l.point.x + 3.0).abs() < 1e-12 && (l.signed_distance + 0.25).abs() < 1e-12);
        let fig = Trajectory::FigureEight { center: [0.0, 0.0], size: 2.0, period: 40.0 };
        for t in [1.0, 9.0, 23.0, 37.5] {
            let p = fig.at(t);
            // Step off the path along its normal by 5 cm: the closest point is back where we started.
            let (s, c) = p.heading.sin_cos();
            let q = fig.closest(p.x - 0.05 * s, p.y + 0.05 * c);
            assert!(
                (q.distance - 0.05).abs() < 1e-9 && (q.signed_distance - 0.05).abs() < 1e-9,
                "t={t}: {q:?}"
            );
            assert!((q.point.t - t).abs() < 1e-6, "t={t}: {}", q.point.t);
        }
    }

    #[test]
    fn wrap_angle_range() {
        for a in [-10.0, -PI, -3.0, 0.0, 3.0, PI, 7.0, 100.0] {
            let w = wrap_angle(a);
            assert!(
                w > -PI && w <= PI && ((a - w) / TAU - ((a - w) / TAU).round()).abs() < 1e-9,
                "{a} -> {w}"
            );
        }
    }
}
