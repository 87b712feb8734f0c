//! The real service end to end: `orchestrator up --actors 2` with the real learner,
//! inference server and actors, over gRPC and over shared memory, on Scene 1.
//!
//! - both transports: the aggregate `/metrics` is scraped and parsed; env steps,
//!   learner updates and the policy version grow; the policy lag stays bounded;
//!   SIGTERM ends the run with no process and no iceoryx2 file of the run left;
//! - gRPC: kill -9 of an actor is repaired (restarted, counted in
//!   `roam_process_restarts_total{role="actor"}`) and training continues; kill -9
//!   of the learner too: it is restarted from its checkpoint and resumes, over shm
//!   as well (where `up` also removes a dead earlier run's shared-memory files);
//! - learning: on Scene 1 with a short step budget the sliding success rate rises
//!   from the first 50 episodes to the last 50, and `up` stops by itself at the
//!   budget (the learner's final checkpoint written, nothing left running);
//! - Double DQN (`algo.kind = ddqn`) runs through the whole service to its budget
//!   with no message rejected, and an actor restarted after kill -9 continues its ε
//!   schedule;
//! - bad messages sent by hand to a learner and an inference server started on
//!   their own are answered INVALID_ARGUMENT, counted by reason, and the replay
//!   size does not move.
//! - with a token (ROAM_TOKEN in `up`'s environment) every link authenticates: the
//!   run trains with nothing refused, and `/metrics` / `/status` of `up` and of a
//!   child answer 401 without the token (`/healthz` stays open).
//!
//! The runs are heavy for 2 cores, so the tests of this binary take turns (`HEAVY`).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Mutex;
use std::time::Duration;

use roam_proto::pb;
use roam_proto::tonic;
use roam_tests::{
    Reaper, Samples, Scratch, alive, children_of, free_port, http_get, http_get_with, logged_addr,
    orchestrator_bin, scrape, scrape_with, scratch as tmp, signal, wait_until,
};

static HEAVY: Mutex<()> = Mutex::new(());
const LIMIT: Duration = Duration::from_secs(120);
/// The learning test's budget and margins (see `up_learns_scene1_…`).
const LEARN_STEPS: u64 = 40_000;
const LEARN_LIMIT: Duration = Duration::from_secs(400);
const MIN_RISE: f64 = 0.15;
const LAST_50_MIN: f64 = 0.5;

/// The settings every run here shares: Scene 1, a budget no test reaches, ports by `up`.
fn common_sets(seed: u64) -> Vec<String> {
    [
        "env.scene=1".to_string(),
        format!("run.seed={seed}"),
        "run.steps=100000000".into(),
        "metrics.learner_addr=127.0.0.1:0".into(),
        "metrics.inference_addr=127.0.0.1:0".into(),
        "metrics.actor_base_port=0".into(),
        "transport.learner_addr=127.0.0.1:0".into(),
        "transport.inference_addr=127.0.0.1:0".into(),
        "up.restart_backoff_ms=100".into(),
    ]
    .into()
}

struct Run {
    up: Child,
    port: u16,
    /// Removed, with the log beside it, when the run is dropped.
    run_dir: Scratch,
    log: PathBuf,
    prefix: String,
    reaper: Reaper,
    /// The run's bearer token (ROAM_TOKEN in `up`'s environment), if any.
    token: Option<roam_telemetry::Token>,
}

fn start(name: &str, transport: &str, seed: u64, extra: &[String]) -> Run {
    start_with_token(name, transport, seed, extra, None)
}

fn start_with_token(name: &str, transport: &str, seed: u64, extra: &[String], token: Option<&str>) -> Run {
    let run_dir = tmp(name);
    let log = run_dir.with_extension("log");
    let port = free_port();
    // Our own iceoryx2 prefix: this run's files are exactly those starting with it.
    let prefix = format!("roamt{}{name}_", std::process::id());
    let mut cmd = Command::new(orchestrator_bin());
    cmd.args(["up", "--actors", "2", "--transport", transport, "--run-dir"]).arg(&run_dir);
    for s in common_sets(seed)
        .into_iter()
        .chain([format!("metrics.addr=127.0.0.1:{port}"), format!("transport.shm.prefix={prefix}")])
        .chain(extra.iter().cloned())
    {
        cmd.args(["--set", &s]);
    }
    // The run's token reaches `up` (and through it every child) as ROAM_TOKEN only;
    // the harness's own environment must not leak one into the other tests.
    cmd.env_remove("ROAM_TOKEN").env_remove("ROAM_TOKEN_FILE");
    if let Some(t) = token {
        cmd.env("ROAM_TOKEN", t);
    }
    let up = cmd
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&log).unwrap())
        .spawn()
        .expect("orchestrator up starts");
    let reaper = Reaper(vec![up.id()]);
    let token = token.map(|t| roam_telemetry::Token::parse(t, "test").unwrap());
    Run { up, port, run_dir, log, prefix, reaper, token }
}

impl Run {
    fn log(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }
    fn status(&self) -> Option<serde_json::Value> {
        let (code, body) =
            http_get_with(&format!("http://127.0.0.1:{}/status", self.port), self.token.as_ref()).ok()?;
        (code == 200).then(|| serde_json::from_str(&body).expect("/status is JSON"))
    }
    fn metrics(&self) -> Samples {
        scrape_with(&format!("http://127.0.0.1:{}/metrics", self.port), self.token.as_ref())
            .expect("aggregate /metrics parses")
    }
    fn wait_healthy(&mut self) -> serde_json::Value {
        let mut s = serde_json::Value::Null;
        let ok = wait_until(LIMIT, || {
            self.status().is_some_and(|v| {
                s = v;
                ["learner", "inference", "actor"].iter().all(|r| s["roles"][r]["all_healthy"] == true)
            })
        });
        assert!(ok, "every role healthy: {s}\n{}", self.log());
        for c in s["children"].as_array().unwrap() {
            self.reaper.0.push(c["pid"].as_u64().unwrap() as u32);
        }
        s
    }
    /// SIGKILLs child `name` (of `role`), waits until `up` counts its restart and
    /// every role is healthy again, and checks it runs as a new process; the new status.
    fn kill_9_and_see_it_restarted(
        &mut self,
        s: &serde_json::Value,
        name: &str,
        role: &str,
    ) -> serde_json::Value {
        let victim = self.pid_of(s, name);
        signal(victim, libc::SIGKILL);
        let ok = wait_until(LIMIT, || {
            self.metrics().get("roam_process_restarts_total", &[("role", role)]).is_some_and(|v| v >= 1.0)
        });
        assert!(ok, "the {role}'s restart is counted\n{}", self.log());
        let s = self.wait_healthy();
        assert_ne!(self.pid_of(&s, name), victim, "{name} runs again as a new process");
        s
    }
    fn pid_of(&self, s: &serde_json::Value, name: &str) -> u32 {
        s["children"].as_array().unwrap().iter().find(|c| c["name"] == name).unwrap()["pid"].as_u64().unwrap()
            as u32
    }
    /// SIGTERM, bounded wait; asserts a clean exit and nothing left behind.
    fn stop(mut self) {
        signal(self.up.id(), libc::SIGTERM);
        self.ended_clean("after SIGTERM", LIMIT);
    }

    /// Waits (up to `limit`) for `up` to exit, then asserts the clean end: exit 0, no
    /// process of the run and no iceoryx2 file of it left, a final checkpoint.
    fn ended_clean(&mut self, how: &str, limit: Duration) {
        assert!(wait_until(limit, || !alive(self.up.id())), "up exits {how}\n{}", self.log());
        let ok = self.up.wait().unwrap().success();
        assert!(ok, "up exits 0 {how}\n{}", self.log());
        assert!(children_of(self.up.id()).is_empty());
        for &pid in &self.reaper.0 {
            assert!(!alive(pid), "process {pid} outlived up");
        }
        let left = iceoryx_files(&self.prefix);
        assert!(left.is_empty(), "iceoryx2 resources of the run left behind: {left:?}");
        assert!(
            std::fs::read_dir(self.run_dir.join("checkpoints")).unwrap().count() > 0,
            "the learner checkpointed {how}"
        );
    }
}

/// Files under /dev/shm and iceoryx2's root path (/tmp/iceoryx2) whose name starts with `prefix`.
fn iceoryx_files(prefix: &str) -> Vec<PathBuf> {
    fn walk(dir: &Path, prefix: &str, out: &mut Vec<PathBuf>) {
        let Ok(entries) = std::fs::read_dir(dir) else { return };
        for e in entries.flatten() {
            let p = e.path();
            if e.file_name().to_string_lossy().starts_with(prefix) {
                out.push(p.clone());
            }
            if p.is_dir() {
                walk(&p, prefix, out);
            }
        }
    }
    let mut out = Vec::new();
    walk(Path::new("/dev/shm"), prefix, &mut out);
    walk(Path::new("/tmp/iceoryx2"), prefix, &mut out);
    out
}

/// env steps, updates, policy version (learner's) of one aggregate scrape.
fn figures(s: &Samples) -> (f64, f64, f64) {
    (
        s.sum("roam_env_steps_total", &[]),
        s.sum("roam_learner_updates_total", &[]),
        s.max("roam_policy_version", &[("role", "learner")]).unwrap_or(0.0),
    )
}

/// Waits until steps, updates and version all exceed `than`; returns the new figures.
fn wait_growth(run: &Run, than: (f64, f64, f64)) -> (f64, f64, f64) {
    let mut now = than;
    let ok = wait_until(LIMIT, || {
        now = figures(&run.metrics());
        now.0 > than.0 && now.1 > than.1 && now.2 > than.2
    });
    assert!(ok, "steps/updates/version grow past {than:?}: now {now:?}\n{}", run.log());
    now
}

/// The service trains over `transport`: figures grow twice, lag stays bounded.
fn trains_over(run: &Run) {
    let a = wait_growth(run, (0.0, 0.0, 0.0));
    let t_a = std::time::Instant::now();
    let b = wait_growth(run, a);
    std::thread::sleep(Duration::from_secs(3));
    let m = run.metrics();
    let (_, _, version) = figures(&m);
    // The learner publishes every `learner.publish_every` updates; what it ingests
    // lags by the transitions buffered on the way (actor batch, transport queues,
    // HTTP/2 windows), a bounded amount of data. In time: at most a few seconds of
    // publishing, whatever the machine's speed (the unbounded-window bug this guards
    // against buffered over a minute).
    let versions_per_s = (version - a.2) / t_a.elapsed().as_secs_f64();
    let lag = m.max("roam_policy_lag", &[]).expect("roam_policy_lag is exported");
    let bound = 10.0 + 8.0 * versions_per_s;
    assert!(
        (0.0..=bound).contains(&lag),
        "policy lag {lag} versions <= {bound:.0} (8 s at {versions_per_s:.1} versions/s; versions now {b:?})"
    );
}

#[test]
fn up_over_grpc_trains_survives_kill_9_of_an_actor_and_stops_clean() {
    let _turn = HEAVY.lock().unwrap_or_else(|e| e.into_inner());
    let mut run = start("grpc", "grpc", 1, &[]);
    let s = run.wait_healthy();
    assert_eq!(s["transport"], "grpc");
    trains_over(&run);

    run.kill_9_and_see_it_restarted(&s, "actor-0", "actor");
    // Training goes on after the restart.
    let now = figures(&run.metrics());
    wait_growth(&run, now);
    run.stop();
}

/// A learner killed with SIGKILL is restarted from its last checkpoint (over gRPC):
/// it resumes (its policy version continues past the checkpoint's), its actors are
/// restarted to reconnect, and training goes on.
#[test]
fn up_over_grpc_restarts_a_killed_learner_from_its_checkpoint() {
    let _turn = HEAVY.lock().unwrap_or_else(|e| e.into_inner());
    let mut run = start("lrestart", "grpc", 6, &["learner.checkpoint_every=200".into()]);
    let s = run.wait_healthy();
    let latest = run.run_dir.join("checkpoints/latest");
    assert!(wait_until(LIMIT, || latest.is_file()), "a first checkpoint\n{}", run.log());
    let learned =
        |m: &Samples| (m.max("roam_learner_env_steps", &[]).unwrap_or(0.0), figures(m).1, figures(m).2);
    let before = learned(&run.metrics());
    run.kill_9_and_see_it_restarted(&s, "learner", "learner");
    // Resumed, not restarted from scratch: the run's step count, updates and version
    // all continue past what they were before the kill.
    let mut now = before;
    let grew = wait_until(LIMIT, || {
        now = learned(&run.metrics());
        now.0 > before.0 && now.1 > before.1 && now.2 > before.2
    });
    assert!(grew, "training continues after the restart: {before:?} -> {now:?}\n{}", run.log());
    assert!(run.log().contains("resuming from checkpoint"), "the new learner resumed\n{}", run.log());
    run.stop();
}

/// Over shared memory too, a learner killed with SIGKILL is restarted from its
/// checkpoint and training goes on (the actors' pushes wait for the new learner's
/// subscriber); SIGTERM then leaves no iceoryx2 file of the run. At its start `up`
/// removes the shared-memory files of an earlier `up` that is gone.
#[test]
fn up_over_shm_restarts_a_killed_learner_and_cleans_stale_shared_memory() {
    let _turn = HEAVY.lock().unwrap_or_else(|e| e.into_inner());
    // A file as a killed `up` (pid 99999999 is above any pid_max) leaves behind.
    let stale = Path::new("/dev/shm/up99999999x1_roam_test_global_mgmt");
    std::fs::write(stale, b"0123456789abcdef").unwrap();
    let mut run = start("shmlrestart", "shm", 7, &["learner.checkpoint_every=200".into()]);
    let s = run.wait_healthy();
    assert!(!stale.exists(), "up removed the stale shared-memory file of a dead run\n{}", run.log());
    let latest = run.run_dir.join("checkpoints/latest");
    assert!(wait_until(LIMIT, || latest.is_file()), "a first checkpoint\n{}", run.log());
    let learned =
        |m: &Samples| (m.max("roam_learner_env_steps", &[]).unwrap_or(0.0), figures(m).1, figures(m).2);
    let before = learned(&run.metrics());
    run.kill_9_and_see_it_restarted(&s, "learner", "learner");
    let mut now = before;
    let grew = wait_until(LIMIT, || {
        now = learned(&run.metrics());
        now.0 > before.0 && now.1 > before.1 && now.2 > before.2
    });
    assert!(grew, "training continues over shm after the restart: {before:?} -> {now:?}\n{}", run.log());
    run.stop();
}

#[test]
fn up_over_shm_trains_and_leaves_no_shared_memory() {
    let _turn = HEAVY.lock().unwrap_or_else(|e| e.into_inner());
    let mut run = start("shm", "shm", 2, &[]);
    let s = run.wait_healthy();
    assert_eq!(s["transport"], "shm");
    assert!(!iceoryx_files(&run.prefix).is_empty(), "the run does use shared memory under its prefix");
    trains_over(&run);
    run.stop();
}

#[test]
fn up_with_a_token_trains_and_refuses_scrapes_without_it() {
    let _turn = HEAVY.lock().unwrap_or_else(|e| e.into_inner());
    let mut run = start_with_token("token", "grpc", 5, &[], Some("e2e-run-token_42"));
    run.wait_healthy(); // /status with the token
    // Every gRPC link checks the token: the actors' Act and Push and the inference
    // server's Weights stream get through, so the figures grow, and nothing is refused.
    trains_over(&run);
    let m = run.metrics();
    assert_eq!(m.sum("roam_rejected_messages_total", &[("reason", "unauthenticated")]), 0.0);
    // Without the token: /metrics and /status are refused, on `up` and on a child;
    // /healthz stays open for probes.
    let learner_metrics = resolved_key(&run.run_dir, "metrics", "learner_addr");
    for url in [
        format!("http://127.0.0.1:{}/metrics", run.port),
        format!("http://127.0.0.1:{}/status", run.port),
        format!("http://{learner_metrics}/metrics"),
    ] {
        let (code, _) = http_get(&url).unwrap();
        assert_eq!(code, 401, "{url} without the token");
        assert_eq!(http_get_with(&url, run.token.as_ref()).unwrap().0, 200, "{url} with the token");
    }
    assert_eq!(http_get(&format!("http://{learner_metrics}/healthz")).unwrap().0, 200);
    run.stop();
}

/// A string key of the run's resolved `config.toml` (what `up` gave its children).
fn resolved_key(run_dir: &Path, section: &str, key: &str) -> String {
    let text = std::fs::read_to_string(run_dir.join("config.toml")).expect("the run's config.toml");
    let mut current = "";
    for line in text.lines().map(str::trim) {
        if let Some(name) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
            current = name;
        } else if current == section
            && let Some((k, v)) = line.split_once('=')
            && k.trim() == key
        {
            return v.trim().trim_matches('"').to_owned();
        }
    }
    panic!("no {section}.{key} in {}/config.toml:\n{text}", run_dir.display())
}

/// Success rate (0..=1) of some `episodes.csv` rows (the `outcome` column).
fn success_rate(rows: &[Vec<String>], outcome_col: usize) -> f64 {
    rows.iter().filter(|r| r[outcome_col] == "success").count() as f64 / rows.len().max(1) as f64
}

/// `episodes.csv` of a finished run: header and rows.
struct Episodes {
    header: Vec<String>,
    rows: Vec<Vec<String>>,
}

impl Episodes {
    fn col(&self, name: &str) -> usize {
        self.header.iter().position(|c| c == name).unwrap_or_else(|| panic!("a {name} column"))
    }
    /// Share (0..=1) of the episodes reported by actor 0.
    fn share_of_actor_0(&self) -> f64 {
        let actor = self.col("actor");
        self.rows.iter().filter(|r| r[actor] == "0").count() as f64 / self.rows.len().max(1) as f64
    }
}

/// Waits (up to `limit`) for `up` to stop by itself at its budget, checks the clean
/// end, and returns the run's episodes (removing its files).
fn finish_at_budget(mut run: Run, steps: u64, limit: Duration) -> Episodes {
    run.ended_clean(&format!("by itself at its budget (run.steps = {steps})"), limit);
    let csv = std::fs::read_to_string(run.run_dir.join("episodes.csv")).unwrap();
    let mut lines = csv.lines();
    let header = lines.next().unwrap().split(',').map(str::to_owned).collect();
    let rows = lines.map(|l| l.split(',').map(str::to_owned).collect()).collect();
    Episodes { header, rows }
}

#[test]
fn up_learns_scene1_and_stops_by_itself_at_its_budget() {
    let _turn = HEAVY.lock().unwrap_or_else(|e| e.into_inner());
    // LEARN_STEPS env steps of the default service config on Scene 1. Measured over
    // seeds 0-4 and five runs of this test (docs/results.md, "up learns Scene 1"):
    // first 50 episodes 0.22-0.60 (it can learn within them), last 50 0.78-0.98,
    // rise 0.22-0.66 — hence last >= 0.5 and a rise >= 0.15. With 5-step returns
    // (the default since) seeds 0-4: first 50 0.28-0.48, last 50 0.90-1.00, rise 0.50-0.64;
    // with two learner threads and 128-row batches (the default since): first 50
    // 0.18-0.38, last 50 0.90-0.96, rise 0.56-0.72, actor 0 54-58 % of the episodes;
    // with TD3 at lr 1e-3 and layer-normalised critics (the default since): first 50
    // 0.36-0.52, last 50 0.92-1.00, rise 0.42-0.64, actor 0 51-57 %.
    let mut run = start("learn", "shm", 0, &[format!("run.steps={LEARN_STEPS}")]);
    run.wait_healthy();
    let ep = finish_at_budget(run, LEARN_STEPS, LEARN_LIMIT);
    let rows = &ep.rows;
    assert!(rows.len() >= 150, "at least 150 episodes in {LEARN_STEPS} steps, got {}", rows.len());
    // Both actors' data reaches the learner (over shm a first-come receive once
    // starved actor 1 completely).
    let from_0 = ep.share_of_actor_0();
    assert!((0.25..=0.75).contains(&from_0), "actor 0 reported {:.0} % of the episodes", 100.0 * from_0);
    let outcome = ep.col("outcome");
    let first = success_rate(&rows[..50], outcome);
    let last = success_rate(&rows[rows.len() - 50..], outcome);
    assert!(
        last >= LAST_50_MIN && last - first >= MIN_RISE,
        "success rate rises: first 50 episodes {first:.2}, last 50 {last:.2} (want >= {LAST_50_MIN} and a rise \
         >= {MIN_RISE}), {} episodes",
        rows.len()
    );
}

/// Double DQN through the whole service over gRPC: the inference server answers
/// grid actions, the actors explore ε-greedily, the learner accepts every batch (an
/// off-grid action would be rejected and counted), and the run ends at its budget.
#[test]
fn up_runs_double_dqn_to_its_budget_over_grpc() {
    let _turn = HEAVY.lock().unwrap_or_else(|e| e.into_inner());
    const STEPS: u64 = 10_000;
    let mut run = start("ddqn", "grpc", 4, &["algo.kind=\"ddqn\"".into(), format!("run.steps={STEPS}")]);
    let s = run.wait_healthy();
    // kill -9 of actor 0 once it has episodes in the run: the restarted actor
    // continues its ε schedule (ε < 1) instead of starting over at ε = 1.
    let episodes_of_0 = |run: &Run| {
        let csv = std::fs::read_to_string(run.run_dir.join("episodes.csv")).unwrap_or_default();
        csv.lines().skip(1).filter(|l| l.split(',').nth(1) == Some("0")).count()
    };
    assert!(wait_until(LIMIT, || episodes_of_0(&run) >= 3), "actor 0 finishes episodes\n{}", run.log());
    let victim = run.pid_of(&s, "actor-0");
    signal(victim, libc::SIGKILL);
    let restarted_epsilon = |log: &str| {
        let starts: Vec<&str> =
            log.lines().filter(|l| l.contains("actor starts (ε-greedy)") && l.contains("id=0")).collect();
        (starts.len() >= 2).then(|| {
            let e = starts.last().unwrap().split("epsilon=").nth(1).unwrap();
            e.split_whitespace().next().unwrap().parse::<f32>().unwrap()
        })
    };
    assert!(wait_until(LIMIT, || restarted_epsilon(&run.log()).is_some()), "actor 0 restarts\n{}", run.log());
    let eps = restarted_epsilon(&run.log()).unwrap();
    assert!(eps < 0.9, "the restarted actor's ε continues the schedule: {eps}\n{}", run.log());
    let mut rejected = 0.0f64;
    let mut updates = 0.0f64;
    // Scrape while it runs (the aggregate endpoint goes away with `up`).
    wait_until(LIMIT, || {
        let Ok(m) = scrape(&format!("http://127.0.0.1:{}/metrics", run.port)) else { return true };
        rejected = m.sum("roam_rejected_messages_total", &[]);
        updates = updates.max(m.sum("roam_learner_updates_total", &[]));
        !alive(run.up.id()) || updates > 1000.0
    });
    assert_eq!(rejected, 0.0, "no transition or observation of the ddqn run was rejected");
    assert!(updates > 1000.0, "the ddqn learner updates ({updates})\n{}", run.log());
    let ep = finish_at_budget(run, STEPS, LIMIT);
    assert!(ep.rows.len() >= 20, "episodes are reported, got {}", ep.rows.len());
    let from_0 = ep.share_of_actor_0();
    assert!((0.2..=0.8).contains(&from_0), "actor 0 reported {:.0} % of the episodes", 100.0 * from_0);
}

/// More envs per actor than a batch of the shared-memory frame has episode slots
/// (16): with a 5-step limit all 32 envs time out in the same step, so one batch
/// carries 32 episode reports. Over gRPC the learner must take them (the limit is
/// the actor's envs), not refuse the batch and with it the actor.
#[test]
fn up_over_grpc_takes_more_episodes_per_batch_than_an_shm_frame_holds() {
    let _turn = HEAVY.lock().unwrap_or_else(|e| e.into_inner());
    const STEPS: u64 = 4_000;
    let sets = ["actor.envs=32".to_string(), "env.nav.max_steps=5".into(), format!("run.steps={STEPS}")];
    let mut run = start("many-envs", "grpc", 2, &sets);
    run.wait_healthy();
    assert!(wait_until(LIMIT, || !alive(run.up.id())), "up exits by itself\n{}", run.log());
    let log = run.log();
    assert!(!log.contains("too_large"), "no batch was refused as too large\n{log}");
    assert!(log.contains("run complete (0 restarts)"), "no role was restarted\n{log}");
    let ep = finish_at_budget(run, STEPS, LIMIT);
    // 4,000 steps of 5-step episodes over two actors: about 800 episodes.
    assert!(ep.rows.len() >= 600, "every episode reaches episodes.csv, got {}", ep.rows.len());
}

// ---- bad messages, against roles started by hand ----------------------------

fn role(args: &[&str], sets: &[String], log: &Path) -> Child {
    let mut cmd = Command::new(orchestrator_bin());
    cmd.args(args);
    for s in sets {
        cmd.args(["--set", s]);
    }
    cmd.stdout(Stdio::null()).stderr(std::fs::File::create(log).unwrap()).spawn().expect("role starts")
}

fn read(log: &Path) -> String {
    std::fs::read_to_string(log).unwrap_or_default()
}

fn healthy(port: u16) -> bool {
    http_get(&format!("http://127.0.0.1:{port}/healthz")).is_ok_and(|(c, _)| c == 200)
}

fn good_batch(obs_dim: usize, count: usize) -> pb::TransitionBatch {
    pb::TransitionBatch {
        actor_id: 0,
        seq: 1,
        obs_dim: obs_dim as u32,
        act_dim: 2,
        count: count as u32,
        policy_version: 0,
        obs: vec![0.1; count * obs_dim],
        actions: vec![0.0; count * 2],
        rewards: vec![0.0; count],
        next_obs: vec![0.1; count * obs_dim],
        terminated: vec![false; count],
        truncated: vec![false; count],
        episodes: vec![],
        incarnation: 0,
        steps: Vec::new(),
    }
}

#[test]
fn bad_messages_are_rejected_counted_and_never_reach_the_replay() {
    let _turn = HEAVY.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tmp("bad");
    std::fs::create_dir_all(dir.join("checkpoints")).unwrap();
    // Every address is bound by the role itself on port 0 and read from its log.
    let sets = common_sets(3);
    let run_dir = dir.display().to_string();
    let learner_log = dir.join("learner.log");
    let mut learner =
        role(&["learner", "--run-dir", &run_dir, "--metrics-addr", "127.0.0.1:0"], &sets, &learner_log);
    let mut reaper = Reaper(vec![learner.id()]);
    let bound = |child: &mut Child, log: &Path, marker: &str| {
        logged_addr(child, log, marker, LIMIT).unwrap_or_else(|e| panic!("{e}"))
    };
    let lm = bound(&mut learner, &learner_log, "metrics on http://").port();
    let lg = bound(&mut learner, &learner_log, "learner gRPC on ").port();
    assert!(wait_until(LIMIT, || healthy(lm)), "learner healthy\n{}", read(&learner_log));
    let inference_log = dir.join("inference.log");
    let mut inference_sets = sets.clone();
    inference_sets.push(format!("transport.learner_addr=127.0.0.1:{lg}"));
    let mut inference =
        role(&["inference", "--metrics-addr", "127.0.0.1:0"], &inference_sets, &inference_log);
    reaper.0.push(inference.id());
    let im = bound(&mut inference, &inference_log, "metrics on http://").port();
    let ig = bound(&mut inference, &inference_log, "inference gRPC on ").port();
    assert!(wait_until(LIMIT, || healthy(im)), "inference healthy\n{}", read(&inference_log));

    let learner_metrics = format!("http://127.0.0.1:{lm}/metrics");
    let inference_metrics = format!("http://127.0.0.1:{im}/metrics");
    let replay = || scrape(&learner_metrics).unwrap().get("roam_replay_size", &[]).unwrap_or(0.0);
    let replay_before = replay();
    let obs_dim = 24; // 20 laser bins + 4 (the default reduced state)

    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().unwrap();
    let push = |batch: pb::TransitionBatch| -> tonic::Status {
        rt.block_on(async {
            let mut client = pb::learner_client::LearnerClient::connect(format!("http://127.0.0.1:{lg}"))
                .await
                .expect("connect to the learner")
                .max_encoding_message_size(64 << 20);
            client.push(tokio_stream::iter([batch])).await.expect_err("a bad batch is refused")
        })
    };
    let mut nan = good_batch(obs_dim, 4);
    nan.rewards[2] = f32::NAN;
    let mut wrong_dims = good_batch(obs_dim - 1, 4);
    wrong_dims.obs_dim = (obs_dim - 1) as u32;
    let oversized = good_batch(obs_dim, 4097);
    let mut statuses = Vec::new();
    for (what, batch) in [("non_finite", nan), ("dimension", wrong_dims), ("too_large", oversized)] {
        let status = push(batch);
        assert_eq!(status.code(), tonic::Code::InvalidArgument, "{what}: {status:?}");
        statuses.push(status.message().to_owned());
    }
    // The count may land a moment after the answer: wait for it (bounded).
    let counted = |url: &str, reason: &str| {
        wait_until(Duration::from_secs(30), || {
            scrape(url).unwrap().get("roam_rejected_messages_total", &[("reason", reason)]).unwrap_or(0.0)
                >= 1.0
        })
    };
    for reason in ["non_finite", "dimension", "too_large"] {
        assert!(counted(&learner_metrics, reason), "learner counts the {reason} rejection; {statuses:?}");
    }
    assert_eq!(replay(), replay_before, "no rejected transition reached the replay");

    // An ObsBatch with the wrong dimension and one with a NaN to the inference server.
    let act = |batch: pb::ObsBatch| -> tonic::Status {
        rt.block_on(async {
            let mut client = pb::inference_client::InferenceClient::connect(format!("http://127.0.0.1:{ig}"))
                .await
                .expect("connect to inference");
            match client.act(tokio_stream::iter([batch])).await {
                Err(status) => status,
                Ok(resp) => {
                    let mut stream = resp.into_inner();
                    match stream.message().await {
                        Err(status) => status,
                        Ok(m) => panic!("a bad ObsBatch was answered: {m:?}"),
                    }
                }
            }
        })
    };
    let obs = |dim: usize, fill: f32| pb::ObsBatch {
        actor_id: 0,
        seq: 1,
        dim: dim as u32,
        batch: 2,
        obs: vec![fill; 2 * dim],
    };
    for (what, batch) in [("dimension", obs(obs_dim + 3, 0.1)), ("non_finite", obs(obs_dim, f32::INFINITY))] {
        let status = act(batch);
        assert_eq!(status.code(), tonic::Code::InvalidArgument, "{what}: {status:?}");
    }
    for reason in ["dimension", "non_finite"] {
        assert!(counted(&inference_metrics, reason), "inference counts the {reason} rejection");
    }

    for child in [inference, learner] {
        signal(child.id(), libc::SIGTERM);
        assert!(wait_until(LIMIT, || !alive(child.id())), "role exits on SIGTERM");
    }
    drop(reaper);
}
