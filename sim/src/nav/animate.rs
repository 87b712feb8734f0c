//! An animated SVG of one navigation episode (`orchestrator eval --render`): the
//! world, goal and whole path drawn once by [`render_svg`], then one group per
//! step with the robot and its lidar rays, shown in turn by a looping SMIL
//! `<animate>` (plays in any browser, no script). Pure: data in, `String` out.

use super::geometry::Vec2;
use super::render::{MARGIN, SCALE, SvgOverlay, TITLE_H, render_svg};
use super::world::World;
use std::fmt::Write;

/// The robot at one step: centre, heading (rad) and the rays of its scan.
#[derive(Debug, Clone, Default)]
pub struct AnimFrame {
    pub position: Vec2,
    pub yaw: f64,
    pub rays: Vec<(Vec2, Vec2)>,
}

/// The episode as an SVG whose frames advance every `frame_dt` seconds and loop.
pub fn render_animated_svg(
    world: &World,
    title: Option<&str>,
    goal: (Vec2, f64),
    robot_radius: f64,
    frames: &[AnimFrame],
    frame_dt: f64,
) -> String {
    let path: Vec<Vec2> = frames.iter().map(|f| f.position).collect();
    let overlay = SvgOverlay { title, goal: Some(goal), trajectory: &path, ..Default::default() };
    let mut s = render_svg(world, &overlay);
    // Reopen the document: the frames go on top of the static picture.
    s.truncate(s.trim_end().trim_end_matches("</svg>").len());
    let (lo, hi) = world.extent();
    let title_h = if title.is_some() { TITLE_H } else { 0.0 };
    let px = |p: Vec2| ((p.x - lo.x) * SCALE + MARGIN, (hi.y - p.y) * SCALE + MARGIN + title_h);
    let n = frames.len().max(1);
    let total = n as f64 * frame_dt;
    for (i, f) in frames.iter().enumerate() {
        if n == 1 {
            s.push_str("<g>\n");
        } else {
            s.push_str("<g display=\"none\">\n");
            animate_frame(&mut s, i, n, total);
        }
        for (from, to) in &f.rays {
            let ((x1, y1), (x2, y2)) = (px(*from), px(*to));
            let _ = writeln!(
                s,
                r##"<line x1="{x1:.1}" y1="{y1:.1}" x2="{x2:.1}" y2="{y2:.1}" stroke="#d22" stroke-width="0.8" stroke-opacity="0.6"/>"##
            );
        }
        let (x, y) = px(f.position);
        let (hx, hy) = px(f.position + Vec2::from_angle(f.yaw) * robot_radius);
        let _ = writeln!(
            s,
            r##"<circle cx="{x:.1}" cy="{y:.1}" r="{:.1}" fill="#27c" fill-opacity="0.6" stroke="#137" stroke-width="2"/>"##,
            robot_radius * SCALE
        );
        let _ = writeln!(
            s,
            r##"<line x1="{x:.1}" y1="{y:.1}" x2="{hx:.1}" y2="{hy:.1}" stroke="#137" stroke-width="2"/>"##
        );
        s.push_str("</g>\n");
    }
    s.push_str("</svg>\n");
    s
}

/// Shows frame `i` of `n` during `[i/n, (i+1)/n)` of every `total`-second loop.
fn animate_frame(s: &mut String, i: usize, n: usize, total: f64) {
    let (a, b) = (i as f64 / n as f64, (i + 1) as f64 / n as f64);
    let (values, times) = if i + 1 == n {
        ("none;inline", format!("0;{a:.6}"))
    } else if i == 0 {
        ("inline;none", format!("0;{b:.6}"))
    } else {
        ("none;inline;none", format!("0;{a:.6};{b:.6}"))
    };
    let _ = writeln!(
        s,
        r#"<animate attributeName="display" values="{values}" keyTimes="{times}" calcMode="discrete" dur="{total:.3}s" repeatCount="indefinite"/>"#
    );
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nav::Scene;

    #[test]
    fn one_group_per_frame_each_shown_once_per_loop() {
        let world = Scene::builtin(1).unwrap().world;
        let frames: Vec<AnimFrame> = (0..3)
            .map(|i| AnimFrame {
                position: Vec2::new(1.0 + i as f64 * 0.1, 1.0),
                yaw: 0.0,
                rays: vec![(Vec2::new(1.0, 1.0), Vec2::new(2.0, 1.0))],
            })
            .collect();
        let svg = render_animated_svg(&world, Some("ep"), (Vec2::new(3.0, 3.0), 0.3), 0.2, &frames, 0.1);
        assert!(svg.starts_with("<svg") && svg.ends_with("</svg>\n"));
        assert_eq!(svg.matches("</svg>").count(), 1);
        assert_eq!(svg.matches("<animate ").count(), 3);
        assert!(svg.contains(r#"values="inline;none" keyTimes="0;0.333333""#), "{svg}");
        assert!(svg.contains(r#"values="none;inline;none" keyTimes="0;0.333333;0.666667""#));
        assert!(svg.contains(r#"values="none;inline" keyTimes="0;0.666667""#));
        assert!(svg.contains(r#"dur="0.300s""#));
    }
}
