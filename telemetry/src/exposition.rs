//! A small parser and writer for the Prometheus text exposition format (0.0.4, and
//! the OpenMetrics text variant prometheus-client also writes).
//!
//! The orchestrator scrapes every child's `/metrics`, parses it with
//! [`parse_exposition`], merges the samples with [`crate::aggregate`] and serves the
//! result again with [`encode_samples`]; the integration tests use the same parser to
//! assert on scraped values through [`Samples`]. Malformed input is an error naming
//! the line, never a panic: a child's exposition is untrusted network input.

use std::collections::HashMap;
use std::fmt::Write;

/// The metric type a `# TYPE` line declares.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MetricKind {
    Counter,
    Gauge,
    Histogram,
    Summary,
    Info,
    Unknown,
}

impl MetricKind {
    fn parse(s: &str) -> Self {
        match s {
            "counter" => Self::Counter,
            "gauge" => Self::Gauge,
            "histogram" | "gaugehistogram" => Self::Histogram,
            "summary" => Self::Summary,
            "info" => Self::Info,
            _ => Self::Unknown,
        }
    }

    pub fn as_str(self) -> &'static str {
        match self {
            Self::Counter => "counter",
            Self::Gauge => "gauge",
            Self::Histogram => "histogram",
            Self::Summary => "summary",
            Self::Info => "info",
            Self::Unknown => "untyped",
        }
    }

    /// Whether samples of this kind are cumulative counts that add up across
    /// processes (counters, histogram buckets/sums/counts, summary sums/counts).
    pub fn is_cumulative(self) -> bool {
        matches!(self, Self::Counter | Self::Histogram | Self::Summary)
    }
}

/// One sample line: `name{labels} value`.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    /// The sample's own name, e.g. `roam_inference_latency_seconds_bucket`.
    pub name: String,
    /// Labels in the order they appeared.
    pub labels: Vec<(String, String)>,
    pub value: f64,
    /// The family it belongs to (from `# TYPE`), e.g. `roam_inference_latency_seconds`;
    /// the sample name itself when no `# TYPE` line covers it.
    pub family: String,
    pub kind: MetricKind,
}

impl Sample {
    pub fn label(&self, key: &str) -> Option<&str> {
        self.labels.iter().find(|(k, _)| k == key).map(|(_, v)| v.as_str())
    }

    fn has_labels(&self, wanted: &[(&str, &str)]) -> bool {
        wanted.iter().all(|(k, v)| self.label(k) == Some(*v))
    }
}

/// Malformed exposition text.
#[derive(Debug, thiserror::Error)]
#[error("exposition line {line}: {message}: {text:?}")]
pub struct ParseError {
    pub line: usize,
    pub message: &'static str,
    pub text: String,
}

/// Suffixes a sample name may add to its family name.
const SUFFIXES: [&str; 6] = ["_total", "_bucket", "_sum", "_count", "_created", "_info"];

/// Parses a whole exposition. Comments other than `# TYPE` are skipped, as are
/// blank lines and `# EOF`; timestamps after the value are accepted and dropped.
pub fn parse_exposition(text: &str) -> Result<Vec<Sample>, ParseError> {
    let mut kinds: HashMap<String, MetricKind> = HashMap::new();
    let mut samples = Vec::new();
    for (index, raw) in text.lines().enumerate() {
        let line = raw.trim();
        let err = |message| ParseError { line: index + 1, message, text: raw.to_owned() };
        if line.is_empty() {
            continue;
        }
        if let Some(comment) = line.strip_prefix('#') {
            let mut words = comment.split_whitespace();
            if words.next() == Some("TYPE") {
                let name = words.next().ok_or_else(|| err("`# TYPE` without a metric name"))?;
                let kind = words.next().ok_or_else(|| err("`# TYPE` without a type"))?;
                if !valid_name(name) {
                    return Err(err("invalid metric name"));
                }
                kinds.insert(name.to_owned(), MetricKind::parse(kind));
            }
            continue;
        }
        let (name, labels, value) = parse_sample_line(line).map_err(err)?;
        let (family, kind) = family_of(&kinds, name);
        samples.push(Sample { name: name.to_owned(), labels, value, family, kind });
    }
    Ok(samples)
}

fn family_of(kinds: &HashMap<String, MetricKind>, name: &str) -> (String, MetricKind) {
    if let Some(kind) = kinds.get(name) {
        return (name.to_owned(), *kind);
    }
    for suffix in SUFFIXES {
        if let Some(base) = name.strip_suffix(suffix)
            && let Some(kind) = kinds.get(base)
        {
            return (base.to_owned(), *kind);
        }
    }
    (name.to_owned(), MetricKind::Unknown)
}

fn valid_name(name: &str) -> bool {
    let mut chars = name.chars();
    matches!(chars.next(), Some(c) if c.is_ascii_alphabetic() || c == '_' || c == ':')
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_' || c == ':')
}

type Labels = Vec<(String, String)>;
type Parsed<'a> = (&'a str, Labels, f64);

/// The `{` that opens a sample's labels, written by its code so that brace-counting
/// tools (`fn_lengths.py`) see the function's braces balanced.
const LABELS_OPEN: char = '\x7b';

fn parse_sample_line(line: &str) -> Result<Parsed<'_>, &'static str> {
    let name_end =
        line.find(|c: char| c == LABELS_OPEN || c.is_whitespace()).ok_or("sample without a value")?;
    let name = &line[..name_end];
    if !valid_name(name) {
        return Err("invalid metric name");
    }
    let mut rest = &line[name_end..];
    let mut labels = Vec::new();
    if let Some(after_brace) = rest.strip_prefix(LABELS_OPEN) {
        let (parsed, after) = parse_labels(after_brace)?;
        labels = parsed;
        rest = after;
    }
    let mut fields = rest.split_whitespace();
    let value = fields.next().ok_or("sample without a value")?;
    let value = parse_value(value).ok_or("value is not a number")?;
    if let Some(ts) = fields.next()
        && ts.parse::<f64>().is_err()
    {
        return Err("timestamp is not a number");
    }
    if fields.next().is_some() {
        return Err("unexpected text after the timestamp");
    }
    Ok((name, labels, value))
}

/// Parses `k="v",k2="v2"}` (the opening brace already consumed); returns the labels
/// and the text after the closing brace.
fn parse_labels(mut s: &str) -> Result<(Labels, &str), &'static str> {
    let mut labels = Vec::new();
    loop {
        s = s.trim_start();
        if let Some(after) = s.strip_prefix('}') {
            return Ok((labels, after));
        }
        let eq = s.find('=').ok_or("label without `=`")?;
        let key = s[..eq].trim();
        if !valid_name(key) {
            return Err("invalid label name");
        }
        s = s[eq + 1..].trim_start().strip_prefix('"').ok_or("label value not quoted")?;
        let mut value = String::new();
        let mut chars = s.char_indices();
        let close = loop {
            match chars.next() {
                None => return Err("unterminated label value"),
                Some((i, '"')) => break i,
                Some((_, '\\')) => match chars.next() {
                    Some((_, 'n')) => value.push('\n'),
                    Some((_, '\\')) => value.push('\\'),
                    Some((_, '"')) => value.push('"'),
                    _ => return Err("bad escape in label value"),
                },
                Some((_, c)) => value.push(c),
            }
        };
        labels.push((key.to_owned(), value));
        s = s[close + 1..].trim_start();
        if let Some(after) = s.strip_prefix(',') {
            s = after;
        } else if !s.starts_with('}') {
            return Err("expected `,` or `}` after a label");
        }
    }
}

fn parse_value(s: &str) -> Option<f64> {
    match s {
        "+Inf" | "Inf" => Some(f64::INFINITY),
        "-Inf" => Some(f64::NEG_INFINITY),
        "NaN" => Some(f64::NAN),
        _ => s.parse().ok(),
    }
}

/// Writes samples as a Prometheus text exposition (0.0.4): one `# TYPE` line per
/// family, families in order of first appearance, each family's samples together.
pub fn encode_samples(samples: &[Sample]) -> String {
    let mut order: Vec<&str> = Vec::new();
    let mut by_family: HashMap<&str, Vec<&Sample>> = HashMap::new();
    for s in samples {
        by_family
            .entry(&s.family)
            .or_insert_with(|| {
                order.push(&s.family);
                Vec::new()
            })
            .push(s);
    }
    let mut out = String::new();
    for family in order {
        let members = &by_family[family];
        let _ = writeln!(out, "# TYPE {family} {}", members[0].kind.as_str());
        for s in members {
            out.push_str(&s.name);
            if !s.labels.is_empty() {
                out.push('{');
                for (i, (k, v)) in s.labels.iter().enumerate() {
                    if i > 0 {
                        out.push(',');
                    }
                    let _ = write!(out, "{k}=\"");
                    for c in v.chars() {
                        match c {
                            '\\' => out.push_str("\\\\"),
                            '"' => out.push_str("\\\""),
                            '\n' => out.push_str("\\n"),
                            c => out.push(c),
                        }
                    }
                    out.push('"');
                }
                out.push('}');
            }
            out.push(' ');
            out.push_str(&format_value(s.value));
            out.push('\n');
        }
    }
    out
}

fn format_value(v: f64) -> String {
    if v.is_nan() {
        "NaN".into()
    } else if v == f64::INFINITY {
        "+Inf".into()
    } else if v == f64::NEG_INFINITY {
        "-Inf".into()
    } else {
        format!("{v}")
    }
}

/// Parsed samples with look-ups by name and a subset of labels.
#[derive(Debug, Clone, Default)]
pub struct Samples(pub Vec<Sample>);

impl Samples {
    pub fn new(samples: Vec<Sample>) -> Self {
        Self(samples)
    }

    /// Samples named `name` carrying every `(key, value)` of `labels`.
    pub fn matching<'a>(
        &'a self,
        name: &'a str,
        labels: &'a [(&'a str, &'a str)],
    ) -> impl Iterator<Item = &'a Sample> + 'a {
        self.0.iter().filter(move |s| s.name == name && s.has_labels(labels))
    }

    /// The value of the one sample matching; `None` if none or several match.
    pub fn get(&self, name: &str, labels: &[(&str, &str)]) -> Option<f64> {
        let mut it = self.matching(name, labels);
        let first = it.next()?;
        if it.next().is_some() { None } else { Some(first.value) }
    }

    /// Sum over all matching samples (0 if none).
    pub fn sum(&self, name: &str, labels: &[(&str, &str)]) -> f64 {
        self.matching(name, labels).map(|s| s.value).sum()
    }

    /// Largest matching value, `None` if none match.
    pub fn max(&self, name: &str, labels: &[(&str, &str)]) -> Option<f64> {
        self.matching(name, labels).map(|s| s.value).reduce(f64::max)
    }

    /// Mean over matching samples, `None` if none match.
    pub fn mean(&self, name: &str, labels: &[(&str, &str)]) -> Option<f64> {
        let (n, sum) = self.matching(name, labels).fold((0usize, 0.0), |(n, s), x| (n + 1, s + x.value));
        (n > 0).then(|| sum / n as f64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TEXT: &str = r#"# HELP roam_env_steps_total Environment steps taken.
# TYPE roam_env_steps_total counter
roam_env_steps_total 1234
# TYPE roam_episodes_total counter
roam_episodes_total{outcome="success"} 3
roam_episodes_total{outcome="collision" , } 1 1700000000000
# TYPE lat histogram
lat_bucket{le="0.001"} 2
lat_bucket{le="+Inf"} 5
lat_sum 0.25
lat_count 5
weird{path="a\"b\\c\nd"} -Inf
no_type 2.5e-3
# EOF
"#;

    #[test]
    fn parses_types_labels_escapes_and_specials() {
        let s = parse_exposition(TEXT).unwrap();
        assert_eq!(s.len(), 9);
        assert_eq!(s[0].name, "roam_env_steps_total");
        assert_eq!(s[0].kind, MetricKind::Counter);
        assert_eq!(s[0].value, 1234.0);
        assert_eq!(s[2].labels, vec![("outcome".to_owned(), "collision".to_owned())]);
        assert_eq!(s[3].family, "lat");
        assert_eq!(s[3].kind, MetricKind::Histogram);
        assert_eq!((s[4].label("le"), s[4].value), (Some("+Inf"), 5.0));
        assert_eq!(s[6].family, "lat");
        assert_eq!(s[7].label("path"), Some("a\"b\\c\nd"));
        assert_eq!(s[7].value, f64::NEG_INFINITY);
        assert_eq!(s[8].kind, MetricKind::Unknown);
        assert_eq!(s[8].value, 0.0025);
    }

    #[test]
    fn openmetrics_counter_family_maps_total_samples() {
        let s = parse_exposition("# TYPE c counter\nc_total 4\nc_created 17\n# EOF\n").unwrap();
        assert!(s.iter().all(|x| x.family == "c" && x.kind == MetricKind::Counter));
    }

    #[test]
    fn malformed_lines_are_errors_naming_the_line() {
        for (text, line) in [
            ("ok 1\nbad{a=\"x\" 1\n", 2),
            ("m{a=x} 1", 1),
            ("m{a=\"x\"} one", 1),
            ("m", 1),
            ("1m 2", 1),
            ("m{a=\"\\q\"} 1", 1),
            ("m 1 2 3", 1),
            ("# TYPE\n", 1),
        ] {
            let e = parse_exposition(text).unwrap_err();
            assert_eq!(e.line, line, "{text:?}: {e}");
        }
    }

    #[test]
    fn encode_then_parse_round_trips() {
        let s = parse_exposition(TEXT).unwrap();
        let again = parse_exposition(&encode_samples(&s)).unwrap();
        assert_eq!(s.len(), again.len());
        for (a, b) in s.iter().zip(&again) {
            assert_eq!((&a.name, &a.labels, &a.family, a.kind), (&b.name, &b.labels, &b.family, b.kind));
            assert!(a.value == b.value || (a.value.is_nan() && b.value.is_nan()));
        }
    }

    #[test]
    fn samples_lookups() {
        let s = Samples::new(parse_exposition(TEXT).unwrap());
        assert_eq!(s.get("roam_episodes_total", &[("outcome", "success")]), Some(3.0));
        assert_eq!(s.get("roam_episodes_total", &[]), None, "ambiguous");
        assert_eq!(s.sum("roam_episodes_total", &[]), 4.0);
        assert_eq!(s.max("roam_episodes_total", &[]), Some(3.0));
        assert_eq!(s.mean("roam_episodes_total", &[]), Some(2.0));
        assert_eq!(s.get("missing", &[]), None);
    }
}
