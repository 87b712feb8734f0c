//! SVG line plots for the experiments (`orchestrator experiment ...`): one pure
//! function from named series to an SVG document with axes, ticks, axis labels and
//! a legend. Every experiment figure (tracking Figs. 12–17, success-rate curves of
//! the tables) goes through [`line_plot`], so they share one look.

use std::fmt::Write;

/// One polyline of a plot.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    /// Dashed stroke (used for references).
    pub dashed: bool,
}

impl Series {
    pub fn new(label: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Self { label: label.into(), points, dashed: false }
    }

    pub fn dashed(mut self) -> Self {
        self.dashed = true;
        self
    }
}

/// Titles and axis options of a plot.
#[derive(Debug, Clone, PartialEq)]
pub struct PlotOptions {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    /// Same scale on both axes (trajectory plots), else each axis fills the frame.
    pub equal_axes: bool,
    /// Fixed y range, else from the data.
    pub y_range: Option<(f64, f64)>,
}

impl PlotOptions {
    pub fn new(title: &str, x_label: &str, y_label: &str) -> Self {
        Self {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            equal_axes: false,
            y_range: None,
        }
    }
}

const WIDTH: f64 = 720.0;
const HEIGHT: f64 = 480.0;
const LEFT: f64 = 70.0;
const RIGHT: f64 = 20.0;
const TOP: f64 = 40.0;
const BOTTOM: f64 = 55.0;
/// Colour-blind-safe palette (Okabe–Ito).
const COLOURS: [&str; 8] =
    ["#000000", "#E69F00", "#56B4E9", "#009E73", "#D55E00", "#0072B2", "#CC79A7", "#F0E442"];

/// A "nice" tick step (1, 2 or 5 × 10^k) giving about `n` ticks over `span`.
fn tick_step(span: f64, n: f64) -> f64 {
    let raw = (span / n).max(f64::MIN_POSITIVE);
    let mag = 10f64.powf(raw.log10().floor());
    let f = raw / mag;
    mag * if f < 1.5 {
        1.0
    } else if f < 3.5 {
        2.0
    } else if f < 7.5 {
        5.0
    } else {
        10.0
    }
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

fn fmt_tick(v: f64, step: f64) -> String {
    let decimals = if step >= 1.0 { 0 } else { (-step.log10().floor()) as usize };
    // A tick a rounding error below zero prints as "0", not "-0.0".
    let v = if v.abs() < 1e-9 * step { 0.0 } else { v };
    format!("{v:.decimals$}")
}

/// `preferred`, or smaller so that `text` fits in `width` pixels.
fn fitted_font_size(text: &str, preferred: f64, width: f64) -> f64 {
    (width / text_width(text, 1.0)).min(preferred)
}

/// Approximate width in pixels of `text` at `font_size` in a sans-serif face
/// (0.62 em per character: DejaVu Sans's digits are 0.64 em, its lower case
/// 0.5–0.65, so a label of digits and letters stays inside).
fn text_width(text: &str, font_size: f64) -> f64 {
    0.62 * font_size * text.chars().count() as f64
}

/// Data range of all finite points, widened when degenerate.
fn range(series: &[Series], pick: impl Fn(&(f64, f64)) -> f64) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for p in series.iter().flat_map(|s| s.points.iter()) {
        let v = pick(p);
        if v.is_finite() {
            lo = lo.min(v);
            hi = hi.max(v);
        }
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo < 1e-12 {
        return (lo - 0.5, hi + 0.5);
    }
    (lo, hi)
}

/// The data window mapped onto the plot frame (pixels).
struct Frame {
    x0: f64,
    x1: f64,
    y0: f64,
    y1: f64,
    pw: f64,
    ph: f64,
}

impl Frame {
    /// The window of `series` (or `opts.y_range`), padded, or with equal scales.
    fn fit(series: &[Series], opts: &PlotOptions) -> Frame {
        let (pw, ph) = (WIDTH - LEFT - RIGHT, HEIGHT - TOP - BOTTOM);
        let (mut x0, mut x1) = range(series, |p| p.0);
        let (mut y0, mut y1) = opts.y_range.unwrap_or_else(|| range(series, |p| p.1));
        if opts.equal_axes {
            // Grow the shorter span so one metre is the same length on both axes.
            let scale = ((x1 - x0) / pw).max((y1 - y0) / ph);
            let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
            (x0, x1) = (cx - scale * pw / 2.0, cx + scale * pw / 2.0);
            (y0, y1) = (cy - scale * ph / 2.0, cy + scale * ph / 2.0);
        } else {
            let pad = 0.03 * (y1 - y0);
            (y0, y1) = (y0 - pad, y1 + pad);
        }
        Frame { x0, x1, y0, y1, pw, ph }
    }

    fn sx(&self, x: f64) -> f64 {
        LEFT + (x - self.x0) / (self.x1 - self.x0) * self.pw
    }

    fn sy(&self, y: f64) -> f64 {
        TOP + self.ph - (y - self.y0) / (self.y1 - self.y0) * self.ph
    }
}

/// Renders `series` as an SVG document (a `String`); non-finite points break a line.
pub fn line_plot(series: &[Series], opts: &PlotOptions) -> String {
    let f = Frame::fit(series, opts);
    let mut s = String::with_capacity(4096 + series.iter().map(|s| s.points.len() * 16).sum::<usize>());
    let _ = write!(
        s,
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{WIDTH}\" height=\"{HEIGHT}\" \
         viewBox=\"0 0 {WIDTH} {HEIGHT}\" font-family=\"sans-serif\" font-size=\"12\">\n\
         <rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n\
         <text x=\"{}\" y=\"22\" text-anchor=\"middle\" font-size=\"{:.1}\">{}</text>\n",
        WIDTH / 2.0,
        fitted_font_size(&opts.title, 15.0, WIDTH - 20.0),
        escape(&opts.title)
    );
    write_axes(&mut s, &f, opts);
    write_lines(&mut s, &f, series);
    write_legend(&mut s, &f, series);
    s.push_str("</svg>\n");
    s
}

/// Ticks, grid, the frame and the axis labels.
fn write_axes(s: &mut String, f: &Frame, opts: &PlotOptions) {
    let (pw, ph) = (f.pw, f.ph);
    let xs = tick_step(f.x1 - f.x0, 8.0);
    let mut t = (f.x0 / xs).ceil() * xs;
    while t <= f.x1 + 1e-9 * xs {
        let px = f.sx(t);
        let _ = writeln!(
            s,
            "<line x1=\"{px:.1}\" y1=\"{TOP}\" x2=\"{px:.1}\" y2=\"{:.1}\" stroke=\"#e0e0e0\"/>\
             <text x=\"{px:.1}\" y=\"{:.1}\" text-anchor=\"middle\">{}</text>",
            TOP + ph,
            TOP + ph + 16.0,
            fmt_tick(t, xs)
        );
        t += xs;
    }
    let ys = tick_step(f.y1 - f.y0, 6.0);
    let mut t = (f.y0 / ys).ceil() * ys;
    while t <= f.y1 + 1e-9 * ys {
        let py = f.sy(t);
        let _ = writeln!(
            s,
            "<line x1=\"{LEFT}\" y1=\"{py:.1}\" x2=\"{:.1}\" y2=\"{py:.1}\" stroke=\"#e0e0e0\"/>\
             <text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"end\">{}</text>",
            LEFT + pw,
            LEFT - 6.0,
            py + 4.0,
            fmt_tick(t, ys)
        );
        t += ys;
    }
    let _ = write!(
        s,
        "<rect x=\"{LEFT}\" y=\"{TOP}\" width=\"{pw}\" height=\"{ph}\" fill=\"none\" stroke=\"black\"/>\n\
         <text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\">{}</text>\n\
         <text x=\"16\" y=\"{:.1}\" text-anchor=\"middle\" transform=\"rotate(-90 16 {:.1})\">{}</text>\n",
        LEFT + pw / 2.0,
        HEIGHT - 14.0,
        escape(&opts.x_label),
        TOP + ph / 2.0,
        TOP + ph / 2.0,
        escape(&opts.y_label)
    );
}

/// One path per series, clipped to the frame.
fn write_lines(s: &mut String, f: &Frame, series: &[Series]) {
    let _ = writeln!(
        s,
        "<clipPath id=\"frame\"><rect x=\"{LEFT}\" y=\"{TOP}\" width=\"{}\" height=\"{}\"/></clipPath>",
        f.pw, f.ph
    );
    for (i, ser) in series.iter().enumerate() {
        let colour = COLOURS[i % COLOURS.len()];
        let dash = if ser.dashed { " stroke-dasharray=\"6 4\"" } else { "" };
        let mut d = String::new();
        let mut pen_down = false;
        for &(x, y) in &ser.points {
            if !(x.is_finite() && y.is_finite()) {
                pen_down = false;
                continue;
            }
            let _ = write!(d, "{}{:.1},{:.1} ", if pen_down { "L" } else { "M" }, f.sx(x), f.sy(y));
            pen_down = true;
        }
        let _ = writeln!(
            s,
            "<path d=\"{}\" fill=\"none\" stroke=\"{colour}\" stroke-width=\"1.5\"{dash} clip-path=\"url(#frame)\"/>",
            d.trim_end()
        );
    }
}

/// The legend inside the frame, on a white box sized to its longest label so it
/// never runs past the frame, in the corner that hides the fewest data points.
fn write_legend(s: &mut String, f: &Frame, series: &[Series]) {
    let label_w = series.iter().map(|ser| text_width(&ser.label, 12.0)).fold(0.0, f64::max);
    let (box_w, box_h) = (label_w + 44.0, 8.0 + 16.0 * series.len() as f64);
    let (bx, by) = legend_corner(f, series, box_w, box_h);
    if !series.is_empty() {
        let _ = writeln!(
            s,
            "<rect x=\"{bx:.1}\" y=\"{by:.1}\" width=\"{box_w:.1}\" height=\"{box_h:.1}\" \
             fill=\"white\" fill-opacity=\"0.85\" stroke=\"#c0c0c0\"/>"
        );
    }
    for (i, ser) in series.iter().enumerate() {
        let colour = COLOURS[i % COLOURS.len()];
        let dash = if ser.dashed { " stroke-dasharray=\"6 4\"" } else { "" };
        let ly = by + 16.0 + 16.0 * i as f64;
        let lx = bx + 8.0;
        let _ = writeln!(
            s,
            "<line x1=\"{lx:.1}\" y1=\"{:.1}\" x2=\"{:.1}\" y2=\"{:.1}\" stroke=\"{colour}\" stroke-width=\"2\"{dash}/>\
             <text x=\"{:.1}\" y=\"{ly:.1}\">{}</text>",
            ly - 4.0,
            lx + 24.0,
            ly - 4.0,
            lx + 30.0,
            escape(&ser.label)
        );
    }
}

/// The first frame corner (top right on a tie) where a `box_w` × `box_h` legend
/// hides the fewest points sampled along every segment (8 per segment, so sparse
/// lines count too).
fn legend_corner(f: &Frame, series: &[Series], box_w: f64, box_h: f64) -> (f64, f64) {
    let (pw, ph) = (f.pw, f.ph);
    let corners = [
        (LEFT + pw - box_w - 6.0, TOP + 6.0),
        (LEFT + pw - box_w - 6.0, TOP + ph - box_h - 6.0),
        (LEFT + 6.0, TOP + 6.0),
        (LEFT + 6.0, TOP + ph - box_h - 6.0),
    ];
    let samples: Vec<(f64, f64)> = series
        .iter()
        .flat_map(|ser| ser.points.windows(2))
        .filter(|w| w.iter().all(|p| p.0.is_finite() && p.1.is_finite()))
        .flat_map(|w| {
            let ((x0, y0), (x1, y1)) = ((f.sx(w[0].0), f.sy(w[0].1)), (f.sx(w[1].0), f.sy(w[1].1)));
            (0..8).map(move |k| {
                let t = k as f64 / 8.0;
                (x0 + t * (x1 - x0), y0 + t * (y1 - y0))
            })
        })
        .collect();
    let hidden = |(bx, by): (f64, f64)| {
        samples.iter().filter(|(x, y)| (bx..=bx + box_w).contains(x) && (by..=by + box_h).contains(y)).count()
    };
    corners.into_iter().min_by_key(|&c| hidden(c)).expect("four corners")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plot_has_one_path_and_legend_entry_per_series() {
        let a = Series::new("a<b", vec![(0.0, 0.0), (1.0, 2.0), (f64::NAN, 1.0), (2.0, 1.0)]);
        let b = Series::new("ref", vec![(0.0, 1.0), (2.0, 1.0)]).dashed();
        let svg = line_plot(&[a, b], &PlotOptions::new("t", "x", "y"));
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
        assert_eq!(svg.matches("<path").count(), 2);
        assert!(svg.contains("a&lt;b") && svg.contains(">ref<"));
        // The NaN breaks the first line into two pieces.
        let first = svg.lines().find(|l| l.starts_with("<path")).unwrap();
        assert_eq!(first.matches('M').count(), 2, "{first}");
    }

    #[test]
    fn ticks_are_nice_numbers() {
        assert_eq!(tick_step(10.0, 5.0), 2.0);
        assert_eq!(tick_step(1.0, 8.0), 0.1);
        assert_eq!(tick_step(300.0, 8.0), 50.0);
    }

    #[test]
    fn legend_fits_the_frame_long_titles_shrink_and_zero_is_not_negative() {
        let long = "DDPG 4-layer (64-64-64) with a much longer label than usual";
        let a = Series::new(long, vec![(0.0, -0.02), (1.0, 1.0)]);
        let title =
            "A title long enough that at 15 px it would run past the edges of the picture, twice over";
        let svg = line_plot(&[a], &PlotOptions::new(title, "x", "y"));
        // Legend box: starts inside the frame and ends at its right edge less 6 px.
        let rect = svg.lines().find(|l| l.contains("fill-opacity")).expect("legend box");
        let num = |key: &str| -> f64 {
            let at = rect.find(&format!("{key}=\"")).unwrap() + key.len() + 2;
            rect[at..].split('"').next().unwrap().parse().unwrap()
        };
        assert!(num("x") >= LEFT && num("x") + num("width") <= WIDTH - RIGHT, "{rect}");
        assert!(num("width") >= text_width(long, 12.0), "{rect}");
        let size = fitted_font_size(title, 15.0, WIDTH - 20.0);
        assert!(size < 15.0 && text_width(title, size) <= WIDTH - 20.0 + 1e-9);
        assert!(!svg.contains(">-0.0<") && !svg.contains(">-0<"), "a negative zero tick");
        assert_eq!(fmt_tick(-1e-17, 0.2), "0.0");
    }

    #[test]
    fn legend_moves_to_the_emptiest_corner() {
        // A curve along the top: the legend goes to a bottom corner.
        let top = Series::new("top", (0..=100).map(|i| (i as f64, 1.0 - 0.001 * i as f64)).collect());
        let low = Series::new("low", vec![(0.0, 0.0), (100.0, 0.0)]);
        let svg = line_plot(&[top, low], &PlotOptions::new("t", "x", "y"));
        let rect = svg.lines().find(|l| l.contains("fill-opacity")).expect("legend box");
        let y: f64 = rect.split("y=\"").nth(1).unwrap().split('"').next().unwrap().parse().unwrap();
        assert!(y > TOP + (HEIGHT - TOP - BOTTOM) / 2.0, "legend at y = {y}: {rect}");
    }
}
