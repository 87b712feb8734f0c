//! Keeps the orchestrator's aggregate counters monotonic across restarts and
//! missed scrapes of the processes it merges.
//!
//! A counter that goes down is, to Prometheus, a reset: `rate()` then counts the
//! whole new value again, and `/status` shows the run going backwards. A child's
//! cumulative samples (counters, histogram buckets / counts / sums, summary counts
//! / sums) fall in two ways: the child misses a scrape (it is restarting, stopped,
//! or slow), and a restarted child counts from 0 again. [`Continuity`] sits between
//! the scrapes and [`crate::aggregate`]:
//!
//! - a source that misses a scrape keeps contributing its last cumulative values
//!   ([`Continuity::retained`]);
//! - a source whose counters drop has restarted: each of its cumulative samples then
//!   gets its last value added to a per-source offset, so the restarted child's
//!   counters continue from its predecessor's. A process that restores its counters
//!   when restarted (the learner resumes `roam_learner_updates_total` from its
//!   checkpoint) is [`Restart::RestoresCounts`]: its offset grows only by the drop
//!   itself (last value − first new value), so the total neither falls nor counts
//!   the restored part twice.
//!
//! Gauges pass through untouched and only while their source answers: a gauge of a
//! process that is gone is not a fact any more. A drop is only a restart if the
//! scrapes arrive in the order the source served them: [`crate::AggregateView`]
//! therefore never overlaps two scrapes, and every scrape still carries the
//! sequence number of its start, so one older than what a source has already seen
//! is not applied (it would look like a drop and add a spurious offset).

use std::collections::HashMap;

use crate::exposition::{MetricKind, Sample};

/// Whether a sample counts up across processes and restarts (see the module docs).
pub fn is_cumulative(sample: &Sample) -> bool {
    sample.kind.is_cumulative() && !(sample.kind == MetricKind::Summary && sample.label("quantile").is_some())
}

/// Whether a drop of this cumulative sample means its process restarted. A
/// histogram's or summary's `_sum` may fall legitimately (negative observations).
fn signals_restart(sample: &Sample) -> bool {
    !(matches!(sample.kind, MetricKind::Histogram | MetricKind::Summary) && sample.name.ends_with("_sum"))
}

/// What a source's counters do when its process is restarted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Restart {
    /// They start again from 0 (Prometheus's convention; actors, inference).
    #[default]
    CountsFromZero,
    /// They start again from values restored from disk (the learner's checkpoint).
    RestoresCounts,
}

type Key = (String, Vec<(String, String)>);

fn key_of(sample: &Sample) -> Key {
    let mut labels = sample.labels.clone();
    labels.sort();
    (sample.name.clone(), labels)
}

/// One cumulative sample of one source: its last raw value and its offset.
#[derive(Debug, Clone)]
struct Tracked {
    sample: Sample,
    raw: f64,
    offset: f64,
}

impl Tracked {
    fn adjusted(&self) -> Sample {
        Sample { value: self.raw + self.offset, ..self.sample.clone() }
    }
}

/// One source's cumulative samples, in order of first appearance.
#[derive(Debug, Default)]
struct SourceState {
    /// Sequence number of the newest scrape applied.
    seq: Option<u64>,
    index: HashMap<Key, usize>,
    tracked: Vec<Tracked>,
    restarts: u64,
}

impl SourceState {
    /// Whether `samples` show a restart: a cumulative sample below its last value.
    fn restarted(&self, samples: &[Sample]) -> bool {
        samples
            .iter()
            .filter(|s| is_cumulative(s) && signals_restart(s))
            .any(|s| self.index.get(&key_of(s)).is_some_and(|&i| s.value < self.tracked[i].raw))
    }

    fn apply(&mut self, samples: &[Sample], restart: Restart) {
        if self.restarted(samples) {
            self.restarts += 1;
            let base: HashMap<Key, f64> = match restart {
                Restart::CountsFromZero => HashMap::new(),
                Restart::RestoresCounts => {
                    samples.iter().filter(|s| is_cumulative(s)).map(|s| (key_of(s), s.value)).collect()
                }
            };
            for t in &mut self.tracked {
                // The new process starts at 0, or at what it restored (never above the
                // last value: a counter that did not drop needs no offset).
                let start = base.get(&key_of(&t.sample)).copied().unwrap_or(0.0).min(t.raw);
                t.offset += t.raw - start;
                t.raw = start;
            }
        }
        for s in samples.iter().filter(|s| is_cumulative(s)) {
            let key = key_of(s);
            match self.index.get(&key) {
                Some(&i) => self.tracked[i].raw = s.value,
                None => {
                    self.index.insert(key, self.tracked.len());
                    self.tracked.push(Tracked { sample: s.clone(), raw: s.value, offset: 0.0 });
                }
            }
        }
    }

    fn retained(&self) -> Vec<Sample> {
        self.tracked.iter().map(Tracked::adjusted).collect()
    }
}

/// Per-source continuity of cumulative samples (see the module docs). Sources are
/// named by a stable key (`role/instance`), which a restarted child keeps.
#[derive(Debug, Default)]
pub struct Continuity {
    sources: HashMap<String, SourceState>,
}

impl Continuity {
    pub fn new() -> Self {
        Self::default()
    }

    /// A successful scrape of `source`, started as scrape number `seq`: its gauges
    /// as scraped, and its cumulative samples continued from its predecessors'
    /// (plus any it no longer exposes, at their last values). A scrape older than
    /// one already applied returns the retained values only, as for a missed one.
    pub fn observe(&mut self, source: &str, restart: Restart, seq: u64, samples: Vec<Sample>) -> Vec<Sample> {
        let state = self.sources.entry(source.to_owned()).or_default();
        if state.seq.is_some_and(|last| seq < last) {
            return state.retained();
        }
        state.seq = Some(seq);
        state.apply(&samples, restart);
        let mut out: Vec<Sample> = samples.into_iter().filter(|s| !is_cumulative(s)).collect();
        out.extend(state.retained());
        out
    }

    /// What `source` contributes when its scrape failed: its last cumulative
    /// values, continued; nothing for a source never scraped.
    pub fn retained(&self, source: &str) -> Vec<Sample> {
        self.sources.get(source).map(SourceState::retained).unwrap_or_default()
    }

    /// How many restarts (counter drops) of `source` were seen.
    pub fn restarts_seen(&self, source: &str) -> u64 {
        self.sources.get(source).map_or(0, |s| s.restarts)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::exposition::{Samples, parse_exposition};

    fn scrape(steps: f64, lat_count: f64, rate: f64) -> Vec<Sample> {
        let text = format!(
            "# TYPE roam_env_steps counter\nroam_env_steps_total {steps}\n\
             # TYPE lat histogram\nlat_bucket{{le=\"+Inf\"}} {lat_count}\nlat_sum -{lat_count}\nlat_count {lat_count}\n\
             # TYPE roam_success_rate gauge\nroam_success_rate {rate}\n"
        );
        parse_exposition(&text).unwrap()
    }

    fn get(samples: &[Sample], name: &str) -> Option<f64> {
        Samples::new(samples.to_vec()).get(name, &[])
    }

    #[test]
    fn a_restarted_source_continues_from_its_predecessor() {
        let mut c = Continuity::new();
        let out = c.observe("actor/actor-0", Restart::CountsFromZero, 0, scrape(100.0, 10.0, 0.5));
        assert_eq!(get(&out, "roam_env_steps_total"), Some(100.0));
        let out = c.observe("actor/actor-0", Restart::CountsFromZero, 1, scrape(150.0, 12.0, 0.6));
        assert_eq!(get(&out, "roam_env_steps_total"), Some(150.0));
        assert_eq!(c.restarts_seen("actor/actor-0"), 0);
        // The new process counts from 0: 150 + 20.
        let out = c.observe("actor/actor-0", Restart::CountsFromZero, 2, scrape(20.0, 1.0, 0.1));
        assert_eq!(get(&out, "roam_env_steps_total"), Some(170.0));
        assert_eq!(get(&out, "lat_count"), Some(13.0));
        assert_eq!(Samples::new(out.clone()).get("lat_bucket", &[("le", "+Inf")]), Some(13.0));
        assert_eq!(get(&out, "roam_success_rate"), Some(0.1), "gauges as scraped");
        assert_eq!(c.restarts_seen("actor/actor-0"), 1);
        // A second restart stacks on the first.
        let out = c.observe("actor/actor-0", Restart::CountsFromZero, 3, scrape(5.0, 0.0, 0.0));
        assert_eq!(get(&out, "roam_env_steps_total"), Some(175.0));
    }

    #[test]
    fn a_missed_scrape_keeps_the_last_cumulative_values_and_drops_gauges() {
        let mut c = Continuity::new();
        assert!(c.retained("actor/actor-1").is_empty(), "never scraped: nothing");
        c.observe("actor/actor-1", Restart::CountsFromZero, 0, scrape(40.0, 3.0, 0.5));
        let kept = c.retained("actor/actor-1");
        assert_eq!(get(&kept, "roam_env_steps_total"), Some(40.0));
        assert_eq!(get(&kept, "lat_count"), Some(3.0));
        assert_eq!(get(&kept, "roam_success_rate"), None);
    }

    #[test]
    fn a_falling_sum_alone_is_no_restart() {
        let mut c = Continuity::new();
        c.observe("a", Restart::CountsFromZero, 0, scrape(10.0, 1.0, 0.0));
        // lat_sum goes from -1 to -2 while every count grows: no offset.
        let out = c.observe("a", Restart::CountsFromZero, 1, scrape(11.0, 2.0, 0.0));
        assert_eq!(c.restarts_seen("a"), 0);
        assert_eq!(get(&out, "lat_sum"), Some(-2.0));
        assert_eq!(get(&out, "roam_env_steps_total"), Some(11.0));
    }

    #[test]
    fn an_older_scrape_arriving_late_is_not_applied() {
        let mut c = Continuity::new();
        c.observe("a", Restart::CountsFromZero, 0, scrape(100.0, 1.0, 0.0));
        c.observe("a", Restart::CountsFromZero, 2, scrape(130.0, 1.0, 0.0));
        // Scrape 1 began before scrape 2 and answers after it, with a smaller value.
        let out = c.observe("a", Restart::CountsFromZero, 1, scrape(120.0, 1.0, 0.0));
        assert_eq!(get(&out, "roam_env_steps_total"), Some(130.0));
        assert_eq!(c.restarts_seen("a"), 0);
        let out = c.observe("a", Restart::CountsFromZero, 3, scrape(131.0, 1.0, 0.0));
        assert_eq!(get(&out, "roam_env_steps_total"), Some(131.0));
    }

    #[test]
    fn a_source_that_restores_its_counts_is_not_counted_twice() {
        let mut c = Continuity::new();
        let updates = |n: f64| parse_exposition(&format!("# TYPE u counter\nu_total {n}\n")).unwrap();
        c.observe("learner/learner", Restart::RestoresCounts, 0, updates(5200.0));
        // Restarted from its checkpoint at 5000 updates: the total stays at 5200 and
        // then grows with each new update.
        let out = c.observe("learner/learner", Restart::RestoresCounts, 1, updates(5000.0));
        assert_eq!(get(&out, "u_total"), Some(5200.0));
        let out = c.observe("learner/learner", Restart::RestoresCounts, 2, updates(5010.0));
        assert_eq!(get(&out, "u_total"), Some(5210.0));
        assert_eq!(c.restarts_seen("learner/learner"), 1);
    }

    #[test]
    fn a_counter_that_disappears_keeps_its_value() {
        let mut c = Continuity::new();
        let two = "# TYPE c counter\nc_total{x=\"1\"} 5\nc_total{x=\"2\"} 7\n";
        c.observe("a", Restart::CountsFromZero, 0, parse_exposition(two).unwrap());
        let out = c.observe(
            "a",
            Restart::CountsFromZero,
            1,
            parse_exposition("# TYPE c counter\nc_total{x=\"1\"} 6\n").unwrap(),
        );
        let s = Samples::new(out);
        assert_eq!(
            (s.get("c_total", &[("x", "1")]), s.get("c_total", &[("x", "2")])),
            (Some(6.0), Some(7.0))
        );
    }
}
