//! RGB pictures of an environment's current state for `render_mode="rgb_array"`:
//! `H × W × 3` bytes, row-major, top row first. Navigation: the world (free space
//! white, obstacles dark grey, outside the arena black), the lidar rays red, the goal
//! green, the robot blue with a white heading line — the colours of
//! `roam_sim::nav::render` (the SVG picture). Tracking: the reference path grey, the
//! reference point green, the robot blue. Pendulum: the rod as Gymnasium draws it
//! (θ = 0 up). Pure computation; the Python side wraps the bytes in a numpy array.

use crate::envs::AnyEnv;
use roam_sim::Pendulum;
use roam_sim::nav::{NavEnv, Vec2};
use roam_sim::tracking::TrackingEnv;

/// Longest side of a navigation or tracking picture (pixels).
const MAX_SIDE: f64 = 480.0;
/// Pixels per metre at most (small worlds are not blown up further).
const MAX_SCALE: f64 = 50.0;
/// Margin around the world (metres).
const MARGIN_M: f64 = 0.25;

const WHITE: [u8; 3] = [255, 255, 255];
const OBSTACLE: [u8; 3] = [64, 64, 64];
const RAY: [u8; 3] = [220, 40, 40];
const GOAL: [u8; 3] = [40, 170, 60];
const ROBOT: [u8; 3] = [40, 90, 220];
const PATH: [u8; 3] = [170, 170, 170];

/// A picture: `height × width × 3` bytes.
pub struct Canvas {
    pub width: usize,
    pub height: usize,
    pub rgb: Vec<u8>,
}

/// Maps world metres to pixels (y up in the world, down in the picture).
#[derive(Clone, Copy)]
struct View {
    lo: Vec2,
    hi_y: f64,
    scale: f64,
}

impl View {
    fn px(&self, p: Vec2) -> (f64, f64) {
        ((p.x - self.lo.x) * self.scale, (self.hi_y - p.y) * self.scale)
    }
    fn world(&self, x: usize, y: usize) -> Vec2 {
        Vec2::new(self.lo.x + (x as f64 + 0.5) / self.scale, self.hi_y - (y as f64 + 0.5) / self.scale)
    }
}

impl Canvas {
    fn new(width: usize, height: usize, fill: [u8; 3]) -> Canvas {
        Canvas { width, height, rgb: fill.repeat(width * height) }
    }

    fn set(&mut self, x: i64, y: i64, c: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as usize) < self.width && (y as usize) < self.height {
            let i = (y as usize * self.width + x as usize) * 3;
            self.rgb[i..i + 3].copy_from_slice(&c);
        }
    }

    /// A filled disc of radius `r` pixels centred at `(cx, cy)`.
    fn disc(&mut self, (cx, cy): (f64, f64), r: f64, c: [u8; 3]) {
        let r = r.max(1.0);
        for y in (cy - r).floor() as i64..=(cy + r).ceil() as i64 {
            for x in (cx - r).floor() as i64..=(cx + r).ceil() as i64 {
                let (dx, dy) = (x as f64 + 0.5 - cx, y as f64 + 0.5 - cy);
                if dx * dx + dy * dy <= r * r {
                    self.set(x, y, c);
                }
            }
        }
    }

    /// A one-pixel line from `a` to `b` (sampled at half-pixel steps).
    fn line(&mut self, a: (f64, f64), b: (f64, f64), c: [u8; 3]) {
        let n = ((b.0 - a.0).abs().max((b.1 - a.1).abs()) * 2.0).ceil().max(1.0) as usize;
        for k in 0..=n {
            let t = k as f64 / n as f64;
            self.set((a.0 + t * (b.0 - a.0)).floor() as i64, (a.1 + t * (b.1 - a.1)).floor() as i64, c);
        }
    }
}

/// A view of the box `[lo, hi]` (plus the margin) fitting [`MAX_SIDE`].
fn view_of(lo: Vec2, hi: Vec2) -> (View, usize, usize) {
    let (lo, hi) = (lo - Vec2::new(MARGIN_M, MARGIN_M), hi + Vec2::new(MARGIN_M, MARGIN_M));
    let side = (hi.x - lo.x).max(hi.y - lo.y).max(1e-3);
    let scale = (MAX_SIDE / side).min(MAX_SCALE);
    let (w, h) = (((hi.x - lo.x) * scale).ceil() as usize, ((hi.y - lo.y) * scale).ceil() as usize);
    (View { lo, hi_y: hi.y, scale }, w.max(1), h.max(1))
}

/// The picture of `env`'s current state.
pub fn render(env: &AnyEnv) -> Canvas {
    match env {
        AnyEnv::Nav(e) => nav(e),
        AnyEnv::Tracking(e) => tracking(e),
        AnyEnv::Pendulum(e) => pendulum(e),
    }
}

fn nav(env: &NavEnv) -> Canvas {
    let world = env.world();
    let (lo, hi) = world.extent();
    let (view, w, h) = view_of(lo, hi);
    let mut c = Canvas::new(w, h, WHITE);
    for y in 0..h {
        for x in 0..w {
            if world.disc_collides(view.world(x, y), 0.0) {
                c.set(x as i64, y as i64, OBSTACLE);
            }
        }
    }
    for (a, b) in env.lidar_rays() {
        c.line(view.px(a), view.px(b), RAY);
    }
    let cfg = env.config();
    c.disc(view.px(env.goal()), cfg.goal_radius * view.scale, GOAL);
    let s = env.robot_state();
    let p = Vec2::new(s.x, s.y);
    c.disc(view.px(p), cfg.robot_radius * view.scale, ROBOT);
    let nose = p + Vec2::new(s.yaw.cos(), s.yaw.sin()) * cfg.robot_radius;
    c.line(view.px(p), view.px(nose), WHITE);
    c
}

fn tracking(env: &TrackingEnv) -> Canvas {
    let traj = &env.config().trajectory;
    let horizon = env.config().episode_time;
    let path: Vec<Vec2> =
        (0..=400).map(|k| traj.at(horizon * k as f64 / 400.0)).map(|p| Vec2::new(p.x, p.y)).collect();
    let s = env.state();
    let robot = Vec2::new(s.x, s.y);
    let (mut lo, mut hi) = (robot, robot);
    for p in &path {
        lo = Vec2::new(lo.x.min(p.x), lo.y.min(p.y));
        hi = Vec2::new(hi.x.max(p.x), hi.y.max(p.y));
    }
    let (view, w, h) = view_of(lo, hi);
    let mut c = Canvas::new(w, h, WHITE);
    for pair in path.windows(2) {
        c.line(view.px(pair[0]), view.px(pair[1]), PATH);
    }
    let r = env.reference().point;
    c.disc(view.px(Vec2::new(r.x, r.y)), 4.0, GOAL);
    c.disc(view.px(robot), 6.0, ROBOT);
    let nose = robot + Vec2::new(s.psi.cos(), s.psi.sin()) * (10.0 / view.scale);
    c.line(view.px(robot), view.px(nose), OBSTACLE);
    c
}

fn pendulum(env: &Pendulum) -> Canvas {
    const SIDE: usize = 250;
    let mut c = Canvas::new(SIDE, SIDE, WHITE);
    let (theta, _) = env.state();
    let centre = (SIDE as f64 / 2.0, SIDE as f64 / 2.0);
    let len = SIDE as f64 * 0.4;
    // θ = 0 points up; positive θ turns counter-clockwise, as in Gymnasium's picture.
    let tip = (centre.0 - len * theta.sin(), centre.1 - len * theta.cos());
    for k in 0..=200 {
        let t = k as f64 / 200.0;
        c.disc((centre.0 + t * (tip.0 - centre.0), centre.1 + t * (tip.1 - centre.1)), 6.0, [204, 77, 77]);
    }
    c.disc(centre, 4.0, [0, 0, 0]);
    c
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env_section::EnvKind;
    use crate::spec::Spec;
    use roam_sim::Env;

    fn count(c: &Canvas, colour: [u8; 3]) -> usize {
        c.rgb.chunks_exact(3).filter(|p| *p == colour).count()
    }

    #[test]
    fn every_kind_draws_its_parts() {
        for kind in [EnvKind::Nav, EnvKind::Tracking, EnvKind::Pendulum] {
            let spec = Spec::resolve(kind, None, &[]).unwrap();
            let mut env = spec.build(1).unwrap().pop().unwrap();
            env.reset(Some(1), &mut vec![0.0; spec.raw_obs_dim()]);
            let c = render(&env);
            assert_eq!(c.rgb.len(), c.width * c.height * 3);
            assert!(
                c.width >= 100 && c.height >= 100 && c.width <= 500,
                "{kind:?}: {}×{}",
                c.width,
                c.height
            );
            if kind != EnvKind::Pendulum {
                assert!(count(&c, ROBOT) > 20 && count(&c, GOAL) > 10, "{kind:?}");
            }
            if kind == EnvKind::Nav {
                assert!(count(&c, OBSTACLE) > 1000 && count(&c, RAY) > 100);
            }
        }
    }
}
