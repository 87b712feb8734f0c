//! The monitoring files in deploy/monitoring/ agree with what roam exposes:
//!
//! - every metric the Grafana dashboard (`grafana-dashboard.json`) and the alert
//!   rules (`alerts.yaml`) name is in the registry the real roles serve (the
//!   learner's, inference's and actors' metric sets, the supervisor's, and the
//!   aggregate endpoint's `roam_scrape_up`), and every metric family roam exposes
//!   has a panel;
//! - the rules pass `promtool check rules`, and `promtool test rules` with
//!   `alerts.test.yaml` shows each alert firing on the series meant to trigger it.
//!
//! promtool comes from Debian's `prometheus` package (.ci/run installs it). A
//! missing promtool fails the test; `ROAM_SKIP_PROMTOOL=1` is the only way to skip
//! it, and says so.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;

use roam_telemetry::{
    ActorMetrics, InferenceMetrics, LearnerMetrics, Registry, SupervisorMetrics, aggregate::SCRAPE_UP,
    encode_registry,
};

fn monitoring() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/monitoring")
}

fn read(name: &str) -> String {
    let p = monitoring().join(name);
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// `(family, sample names)` of every metric the roles register, as scraped.
fn registered() -> Vec<(String, Vec<String>)> {
    let mut text = String::new();
    // A labelled family shows in the exposition once it has a child, as it does in
    // a role once something was rejected or restarted.
    let sets: [fn(&mut Registry); 4] = [
        |r| LearnerMetrics::register(r).rejected.inc_by("dimension", 0),
        |r| InferenceMetrics::register(r).rejected.inc_by("dimension", 0),
        |r| {
            ActorMetrics::register(r);
        },
        |r| SupervisorMetrics::register(r).record_restart("actor"),
    ];
    for register in sets {
        let mut registry = Registry::default();
        register(&mut registry);
        text.push_str(&encode_registry(&registry));
    }
    let mut families: Vec<(String, Vec<String>)> = text
        .lines()
        .filter_map(|l| l.strip_prefix("# TYPE "))
        .filter_map(|l| l.split_once(' '))
        .map(|(name, kind)| {
            let base = name.strip_suffix("_total").unwrap_or(name).to_owned();
            let samples = match kind.trim() {
                "counter" => vec![format!("{base}_total")],
                "histogram" => ["_bucket", "_sum", "_count"].iter().map(|s| format!("{base}{s}")).collect(),
                _ => vec![base.clone()],
            };
            (base, samples)
        })
        .collect();
    families.push((SCRAPE_UP.to_owned(), vec![SCRAPE_UP.to_owned()]));
    families.sort();
    families.dedup();
    families
}

/// Every `roam_…` identifier in `text`.
fn roam_names(text: &str) -> BTreeSet<String> {
    let is_ident = |c: char| c.is_ascii_alphanumeric() || c == '_' || c == ':';
    let mut names = BTreeSet::new();
    let mut rest = text;
    while let Some(i) = rest.find("roam_") {
        let starts_word = rest[..i].chars().next_back().is_none_or(|c| !is_ident(c));
        let end = rest[i..].find(|c| !is_ident(c)).map_or(rest.len(), |e| i + e);
        if starts_word {
            names.insert(rest[i..end].to_owned());
        }
        rest = &rest[end..];
    }
    names
}

/// Selectors `name{…}` in PromQL `exprs` whose name is neither roam's nor
/// Prometheus's own `up`.
fn foreign_selectors(exprs: &[String]) -> Vec<String> {
    let mut out = Vec::new();
    for e in exprs {
        for (i, _) in e.match_indices('{') {
            let name: String =
                e[..i].chars().rev().take_while(|c| c.is_ascii_alphanumeric() || *c == '_').collect();
            let name: String = name.chars().rev().collect();
            // `by (…)`, `without (…)` and functions use `(`; `{` follows a metric or nothing.
            if !name.is_empty() && !name.starts_with("roam_") && name != "up" {
                out.push(format!("{name} in {e:?}"));
            }
        }
    }
    out
}

/// Names in `used` that roam does not expose.
fn unknown(used: &BTreeSet<String>, families: &[(String, Vec<String>)]) -> Vec<String> {
    let exposed: BTreeSet<&str> = families.iter().flat_map(|(_, s)| s.iter().map(String::as_str)).collect();
    used.iter().filter(|n| !exposed.contains(n.as_str())).cloned().collect()
}

/// The PromQL of every panel target of the dashboard.
fn dashboard_exprs() -> Vec<String> {
    let json: serde_json::Value =
        serde_json::from_str(&read("grafana-dashboard.json")).expect("grafana-dashboard.json is JSON");
    let panels = json["panels"].as_array().expect("the dashboard has panels");
    assert!(panels.len() >= 10, "only {} panels", panels.len());
    let mut exprs = Vec::new();
    for p in panels {
        let targets =
            p["targets"].as_array().unwrap_or_else(|| panic!("panel {} has no targets", p["title"]));
        for t in targets {
            let e =
                t["expr"].as_str().unwrap_or_else(|| panic!("a target of panel {} has no expr", p["title"]));
            assert!(
                !roam_names(e).is_empty() || e.contains("up{"),
                "panel {}: {e:?} uses no metric",
                p["title"]
            );
            exprs.push(e.to_owned());
        }
    }
    exprs
}

/// The `expr:` of every rule in alerts.yaml (one line, or a `|` block below it).
fn alert_exprs(yaml: &str) -> Vec<String> {
    let lines: Vec<&str> = yaml.lines().collect();
    let mut exprs = Vec::new();
    for (i, line) in lines.iter().enumerate() {
        let Some(value) = line.trim_start().strip_prefix("expr:") else { continue };
        let indent = line.len() - line.trim_start().len();
        let mut e = value.trim().to_owned();
        if e == "|" || e == ">" {
            e = lines[i + 1..]
                .iter()
                .take_while(|l| l.trim().is_empty() || l.len() - l.trim_start().len() > indent)
                .map(|l| l.trim())
                .collect::<Vec<_>>()
                .join(" ");
        }
        exprs.push(e);
    }
    exprs
}

#[test]
fn the_checks_catch_a_wrong_name() {
    let families = registered();
    let used = roam_names("rate(roam_env_steps_total[1m]) + roam_env_step_total + roam_policy_lag");
    assert_eq!(unknown(&used, &families), ["roam_env_step_total"]);
    let e = ["sum(rate(roam_env_steps[1m]))".to_owned()];
    assert_eq!(unknown(&roam_names(&e[0]), &families), ["roam_env_steps"], "a counter needs _total");
    let e = ["max(upp{role=\"learner\"}) == 0 or up{role=\"x\"}".to_owned()];
    assert_eq!(foreign_selectors(&e).len(), 1);
    let rules = "      - alert: A\n        expr: |\n          max(up) == 0\n          or roam_x > 1\n        for: 1m\n";
    assert_eq!(alert_exprs(rules), ["max(up) == 0 or roam_x > 1"]);
}

#[test]
fn every_metric_the_dashboard_and_alerts_name_is_registered_and_every_family_has_a_panel() {
    let families = registered();
    assert!(families.len() >= 16, "registered: {families:?}");
    let exprs = dashboard_exprs();
    let on_dashboard: BTreeSet<String> = exprs.iter().flat_map(|e| roam_names(e)).collect();
    let missing = unknown(&on_dashboard, &families);
    assert!(missing.is_empty(), "the dashboard uses metrics roam does not expose: {missing:?}");
    let alerts = read("alerts.yaml");
    let missing = unknown(&roam_names(&alerts), &families);
    assert!(missing.is_empty(), "alerts.yaml names metrics roam does not expose: {missing:?}");
    let rules = alert_exprs(&alerts);
    assert_eq!(rules.len(), 4, "alerts.yaml: {rules:?}");
    for r in &rules {
        assert!(!roam_names(r).is_empty(), "the rule {r:?} uses no roam metric");
    }
    let foreign = foreign_selectors(&[exprs, rules].concat());
    assert!(foreign.is_empty(), "selectors of metrics that are not roam's (nor `up`): {foreign:?}");
    let without_panel: Vec<&str> = families
        .iter()
        .filter(|(_, samples)| !samples.iter().any(|s| on_dashboard.contains(s)))
        .map(|(f, _)| f.as_str())
        .collect();
    assert!(
        without_panel.is_empty(),
        "metrics roam exposes that no dashboard panel shows: {without_panel:?}"
    );
}

/// promtool, or `None` when `ROAM_SKIP_PROMTOOL=1` allows doing without it.
fn promtool() -> Option<PathBuf> {
    let found = std::env::var_os("PATH")
        .and_then(|p| std::env::split_paths(&p).map(|d| d.join("promtool")).find(|p| p.is_file()));
    if found.is_none() && std::env::var("ROAM_SKIP_PROMTOOL").as_deref() == Ok("1") {
        eprintln!("SKIPPED: promtool not found and ROAM_SKIP_PROMTOOL=1: the alert rules were not checked");
        return None;
    }
    Some(found.unwrap_or_else(|| {
        panic!(
            "promtool not found on PATH: install Debian's `prometheus` package (`apt-get install -y \
             --no-install-recommends prometheus`, as .ci/run does), or set ROAM_SKIP_PROMTOOL=1 to skip"
        )
    }))
}

#[test]
fn alert_rules_pass_promtool_check_and_their_unit_tests() {
    let Some(promtool) = promtool() else { return };
    let yaml = read("alerts.yaml");
    // The PrometheusRule's `spec:` is a plain rules file indented by two spaces.
    let spec = yaml.split_once("\nspec:\n").expect("alerts.yaml has a spec:").1;
    let rules: String = spec.lines().map(|l| format!("{}\n", l.strip_prefix("  ").unwrap_or(l))).collect();
    assert!(rules.starts_with("groups:"), "spec does not start with groups:\n{rules}");
    let dir = roam_tests::tempdir("promtool");
    std::fs::write(dir.path().join("roam.rules.yaml"), rules).unwrap();
    std::fs::write(dir.path().join("alerts.test.yaml"), read("alerts.test.yaml")).unwrap();
    for args in [["check", "rules", "roam.rules.yaml"], ["test", "rules", "alerts.test.yaml"]] {
        let o = Command::new(&promtool)
            .args(args)
            .current_dir(dir.path())
            .output()
            .unwrap_or_else(|e| panic!("running {}: {e}", promtool.display()));
        let out = format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
        assert!(o.status.success(), "promtool {} failed ({}):\n{out}", args.join(" "), o.status);
        assert!(out.contains("SUCCESS"), "promtool {}:\n{out}", args.join(" "));
    }
}
