//! SVG pictures of a world (the scene figures in `docs/scenes/`), optionally with
//! a robot, its goal, lidar rays and a trajectory drawn on top. A pure function
//! from data to a `String`; writing the file is the caller's business.
//!
//! Colours: obstacles dark grey, grid cells black (unknown cells grey), moving
//! obstacles orange with their path dashed, robot blue, goal green, rays red,
//! trajectory blue.

use super::geometry::{Shape, Vec2};
use super::grid::Cell;
use super::world::{Motion, World};
use std::fmt::Write;

/// What to draw on top of the world.
#[derive(Debug, Clone, Default)]
pub struct SvgOverlay<'a> {
    pub title: Option<&'a str>,
    /// Robot centre, heading (rad) and radius.
    pub robot: Option<(Vec2, f64, f64)>,
    /// Goal centre and goal radius.
    pub goal: Option<(Vec2, f64)>,
    /// Lidar rays as (from, to) segments.
    pub rays: &'a [(Vec2, Vec2)],
    pub trajectory: &'a [Vec2],
}

/// Pixels per metre.
pub(crate) const SCALE: f64 = 60.0;
pub(crate) const MARGIN: f64 = 20.0;
/// Height of the title line (px).
pub(crate) const TITLE_H: f64 = 24.0;

/// Renders `world` (and `overlay`) as a standalone SVG document.
pub fn render_svg(world: &World, overlay: &SvgOverlay) -> String {
    let (lo, hi) = world.extent();
    let title_h = if overlay.title.is_some() { TITLE_H } else { 0.0 };
    let w = (hi.x - lo.x) * SCALE + 2.0 * MARGIN;
    let h = (hi.y - lo.y) * SCALE + 2.0 * MARGIN + title_h;
    let px = |p: Vec2| ((p.x - lo.x) * SCALE + MARGIN, (hi.y - p.y) * SCALE + MARGIN + title_h);
    let mut s = String::new();
    let _ = writeln!(
        s,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w:.0}" height="{h:.0}" viewBox="0 0 {w:.0} {h:.0}">"#
    );
    let _ = writeln!(s, r#"<rect x="0" y="0" width="{w:.0}" height="{h:.0}" fill="white"/>"#);
    if let Some(t) = overlay.title {
        // 15 px, or smaller so a long title fits the picture's width (~0.55 em per
        // character in a sans-serif face).
        let size = ((w - 2.0 * MARGIN) / (0.55 * t.chars().count().max(1) as f64)).min(15.0);
        let _ = writeln!(
            s,
            r#"<text x="{MARGIN}" y="18" font-family="sans-serif" font-size="{size:.1}">{}</text>"#,
            escape(t)
        );
    }

    if let Some(g) = world.grid() {
        // Runs of equal blocking cells per row, as grid-frame rectangles.
        let (origin, yaw) = g.origin();
        let res = g.resolution();
        let (x0, y0) = px(origin);
        let _ = writeln!(
            s,
            r#"<g transform="translate({x0:.2} {y0:.2}) rotate({:.4}) scale({:.4} {:.4})">"#,
            -yaw.to_degrees(),
            res * SCALE,
            -res * SCALE
        );
        for j in 0..g.height() {
            let mut i = 0;
            while i < g.width() {
                let c = g.cell(i, j);
                if c == Cell::Free {
                    i += 1;
                    continue;
                }
                let start = i;
                while i < g.width() && g.cell(i, j) == c {
                    i += 1;
                }
                let fill = if c == Cell::Occupied { "#000" } else { "#bbb" };
                let _ = writeln!(
                    s,
                    r#"<rect x="{start}" y="{j}" width="{}" height="1" fill="{fill}"/>"#,
                    i - start
                );
            }
        }
        s.push_str("</g>\n");
    }

    if let Some(a) = world.arena() {
        let (x0, y0) = px(Vec2::new(a.min.x, a.max.y));
        let _ = writeln!(
            s,
            r##"<rect x="{x0:.2}" y="{y0:.2}" width="{:.2}" height="{:.2}" fill="none" stroke="#222" stroke-width="4"/>"##,
            (a.max.x - a.min.x) * SCALE,
            (a.max.y - a.min.y) * SCALE
        );
    }

    let poly = |pts: &[Vec2]| {
        pts.iter().map(|p| px(*p)).map(|(x, y)| format!("{x:.2},{y:.2}")).collect::<Vec<_>>().join(" ")
    };
    for shape in world.static_shapes() {
        match shape {
            Shape::Circle { center, radius } => {
                let (x, y) = px(*center);
                let _ = writeln!(
                    s,
                    r##"<circle cx="{x:.2}" cy="{y:.2}" r="{:.2}" fill="#555"/>"##,
                    radius * SCALE
                );
            }
            Shape::Segment { a, b } => {
                let ((x1, y1), (x2, y2)) = (px(*a), px(*b));
                let _ = writeln!(
                    s,
                    r##"<line x1="{x1:.2}" y1="{y1:.2}" x2="{x2:.2}" y2="{y2:.2}" stroke="#555" stroke-width="3"/>"##
                );
            }
            Shape::Rect(r) => {
                let _ = writeln!(s, r##"<polygon points="{}" fill="#555"/>"##, poly(&r.corners()));
            }
            Shape::Polygon(p) => {
                let _ = writeln!(s, r##"<polygon points="{}" fill="#555"/>"##, poly(&p.vertices));
            }
        }
    }

    for (m, shape) in world.moving().iter().zip(&world.shapes()[world.static_shapes().len()..]) {
        match &m.motion {
            Motion::PingPong { from, to, .. } => {
                let ((x1, y1), (x2, y2)) = (px(*from), px(*to));
                let _ = writeln!(
                    s,
                    r##"<line x1="{x1:.2}" y1="{y1:.2}" x2="{x2:.2}" y2="{y2:.2}" stroke="#e80" stroke-width="2" stroke-dasharray="6 4"/>"##
                );
            }
            Motion::Orbit { center, radius, .. } => {
                let (x, y) = px(*center);
                let _ = writeln!(
                    s,
                    r##"<circle cx="{x:.2}" cy="{y:.2}" r="{:.2}" fill="none" stroke="#e80" stroke-width="2" stroke-dasharray="6 4"/>"##,
                    radius * SCALE
                );
            }
        }
        if let Shape::Circle { center, radius } = shape {
            let (x, y) = px(*center);
            let _ =
                writeln!(s, r##"<circle cx="{x:.2}" cy="{y:.2}" r="{:.2}" fill="#e80"/>"##, radius * SCALE);
        }
    }

    for (a, b) in overlay.rays {
        let ((x1, y1), (x2, y2)) = (px(*a), px(*b));
        let _ = writeln!(
            s,
            r##"<line x1="{x1:.2}" y1="{y1:.2}" x2="{x2:.2}" y2="{y2:.2}" stroke="#d22" stroke-width="0.8" stroke-opacity="0.7"/>"##
        );
    }
    if overlay.trajectory.len() >= 2 {
        let _ = writeln!(
            s,
            r##"<polyline points="{}" fill="none" stroke="#27c" stroke-width="2"/>"##,
            poly(overlay.trajectory)
        );
    }
    if let Some((g, r)) = overlay.goal {
        let (x, y) = px(g);
        let _ = writeln!(
            s,
            r##"<circle cx="{x:.2}" cy="{y:.2}" r="{:.2}" fill="#3b3" fill-opacity="0.5" stroke="#181" stroke-width="2"/>"##,
            r * SCALE
        );
    }
    if let Some((p, yaw, r)) = overlay.robot {
        let (x, y) = px(p);
        let (hx, hy) = px(p + Vec2::from_angle(yaw) * r);
        let _ = writeln!(
            s,
            r##"<circle cx="{x:.2}" cy="{y:.2}" r="{:.2}" fill="#27c" fill-opacity="0.6" stroke="#137" stroke-width="2"/>"##,
            r * SCALE
        );
        let _ = writeln!(
            s,
            r##"<line x1="{x:.2}" y1="{y:.2}" x2="{hx:.2}" y2="{hy:.2}" stroke="#137" stroke-width="2"/>"##
        );
    }
    s.push_str("</svg>\n");
    s
}

fn escape(t: &str) -> String {
    t.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}
