//! SVG picture of a roadmap (`docs/plots/prm_scene2.svg`): the world drawn by
//! `roam_sim::nav::render_svg`, with roadmap edges, nodes, a planned path and the
//! driven trajectory on top. A pure function returning a `String`.
//!
//! The overlay uses the same world→pixel map as `render_svg` (60 px/m, 20 px
//! margin, 24 px title band); a test checks the two agree, so a change in sim's
//! renderer cannot silently shift the overlay.

use roam_sim::nav::{SvgOverlay, Vec2, World, render_svg};
use std::fmt::Write;

const SCALE: f64 = 60.0;
const MARGIN: f64 = 20.0;
const TITLE_H: f64 = 24.0;

/// What to draw.
#[derive(Debug, Clone, Default)]
pub struct RoadmapPicture<'a> {
    pub title: Option<&'a str>,
    pub nodes: &'a [Vec2],
    /// Undirected roadmap edges.
    pub edges: &'a [(Vec2, Vec2)],
    /// Edges of a second strategy drawn dashed underneath (e.g. the straight-line
    /// roadmap under the value-linkage one); empty for none.
    pub other_edges: &'a [(Vec2, Vec2)],
    /// The planned path (start … goal).
    pub path: &'a [Vec2],
    /// The driven trajectory.
    pub trajectory: &'a [Vec2],
    pub robot_radius: f64,
}

/// The world and the roadmap as one SVG document.
pub fn roadmap_svg(world: &World, pic: &RoadmapPicture) -> String {
    let base =
        render_svg(world, &SvgOverlay { title: pic.title, trajectory: pic.trajectory, ..Default::default() });
    let (lo, hi) = world.extent();
    let title_h = if pic.title.is_some() { TITLE_H } else { 0.0 };
    let px = |p: Vec2| ((p.x - lo.x) * SCALE + MARGIN, (hi.y - p.y) * SCALE + MARGIN + title_h);
    let mut s = base.trim_end().strip_suffix("</svg>").unwrap_or(&base).to_string();
    let line = |s: &mut String, a: Vec2, b: Vec2, style: &str| {
        let ((x1, y1), (x2, y2)) = (px(a), px(b));
        let _ = writeln!(s, r#"<line x1="{x1:.1}" y1="{y1:.1}" x2="{x2:.1}" y2="{y2:.1}" {style}/>"#);
    };
    for (a, b) in pic.other_edges {
        line(&mut s, *a, *b, r##"stroke="#c9a" stroke-width="1" stroke-dasharray="3 3""##);
    }
    for (a, b) in pic.edges {
        line(&mut s, *a, *b, r##"stroke="#8ac" stroke-width="1""##);
    }
    for p in pic.nodes {
        let (x, y) = px(*p);
        let _ = writeln!(s, r##"<circle cx="{x:.1}" cy="{y:.1}" r="2.5" fill="#246"/>"##);
    }
    for w in pic.path.windows(2) {
        line(&mut s, w[0], w[1], r##"stroke="#e60" stroke-width="3""##);
    }
    for (i, p) in pic.path.iter().enumerate() {
        let (x, y) = px(*p);
        let end = i == 0 || i + 1 == pic.path.len();
        let (fill, r) = if end { ("#3b3", pic.robot_radius * SCALE) } else { ("#e60", 4.0) };
        let _ =
            writeln!(s, r##"<circle cx="{x:.1}" cy="{y:.1}" r="{r:.1}" fill="{fill}" fill-opacity="0.8"/>"##);
    }
    s.push_str("</svg>\n");
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use roam_sim::nav::Scene;

    #[test]
    fn overlay_uses_the_renderers_pixel_map() {
        let w = Scene::builtin(2).unwrap().world;
        let p = Vec2::new(1.25, 6.5);
        for title in [None, Some("t")] {
            let reference =
                render_svg(&w, &SvgOverlay { title, robot: Some((p, 0.0, 0.2)), ..Default::default() });
            let ours = roadmap_svg(
                &w,
                &RoadmapPicture { title, path: &[p], robot_radius: 0.2, ..Default::default() },
            );
            let (lo, hi) = w.extent();
            let th = if title.is_some() { TITLE_H } else { 0.0 };
            let (x, y) = ((p.x - lo.x) * SCALE + MARGIN, (hi.y - p.y) * SCALE + MARGIN + th);
            assert!(
                reference.contains(&format!(r#"cx="{x:.2}" cy="{y:.2}""#)),
                "sim's renderer moved: {reference}"
            );
            assert!(ours.contains(&format!(r#"cx="{x:.1}" cy="{y:.1}""#)));
            assert!(ours.ends_with("</svg>\n") && ours.matches("</svg>").count() == 1);
        }
    }
}
