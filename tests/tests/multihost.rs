//! The service across test hosts with real network faults (`roam_tests::multihost`):
//! the learner, the inference server and two actors each in its own network
//! namespace, started as the real roles with real addresses on a bridge, every link
//! through a fault-injecting proxy (the kernels here have no netem), and `ip link` /
//! `tc tbf` on the hosts' links. Needs root, as CI has; it never skips.
//!
//! - 5 ms ± 2 ms round trip with 1 % of chunks stalled for a retransmission timeout:
//!   env steps and updates both grow in every 10 s window.
//! - A 15 s hard partition of one actor (its link down), then healed: the same actor
//!   process reconnects by itself and steps again within 10 s of the heal, the
//!   learner never stops, the other actor is not slowed, and at most the one batch
//!   in flight is lost and none reaches the replay twice (Push is acknowledged per
//!   batch; counted from the actors' `roam_actor_transitions_pushed_total` and the
//!   learner's `roam_learner_env_steps` once both actors are frozen; printed with
//!   the duplicates the learner dropped and the actor's reconnect log lines).
//! - A 100 Mbit/s cap on the learner's link: the policy lag stays within twice its
//!   value on an uncapped link (both printed).
//! - Over mTLS across hosts, the single-host reliability cases: a bad batch from
//!   another host is refused and counted; kill -9 of one role of each kind (an
//!   actor, the inference server, the learner) is repaired by restarting it as
//!   `up` would (the learner with `--auto-resume`), training goes on, the learner
//!   resumes from its checkpoint (its counters do not start again from zero) and no
//!   link refuses anyone's credentials.
//!
//! One scenario at a time (two cores): each test takes the `TURN` lock.

use std::sync::Mutex;
use std::time::{Duration, Instant};

use roam_proto::transport::TransitionSink;
use roam_proto::transport::grpc::GrpcTransitionSink;
use roam_tests::fault_proxy::Faults;
use roam_tests::multihost::{Cluster, quick_sets};
use roam_tests::wait_until;

static TURN: Mutex<()> = Mutex::new(());

const START: Duration = Duration::from_secs(120);

/// (Σ actors' env steps, the learner's updates), from their `/metrics`.
fn totals(c: &Cluster) -> (f64, f64) {
    let steps = (0..c.actors)
        .map(|i| c.scrape(&format!("actor{i}")).map(|m| m.sum("roam_env_steps_total", &[])).unwrap_or(0.0))
        .sum();
    let updates = c.scrape("learner").map(|m| m.sum("roam_learner_updates_total", &[])).unwrap_or(0.0);
    (steps, updates)
}

/// The learner's updates alone (no actor is scraped: a partitioned one would hold the
/// caller up for its scrape timeout, which made an earlier "15 s" partition last 35 s).
fn updates(c: &Cluster) -> f64 {
    c.scrape("learner").map(|m| m.sum("roam_learner_updates_total", &[])).unwrap_or(0.0)
}

fn actor_steps(c: &Cluster, i: usize) -> Option<f64> {
    c.scrape(&format!("actor{i}")).ok().map(|m| m.sum("roam_env_steps_total", &[]))
}

/// Waits for the first updates (the warm-up and `replay.min_size` are behind).
fn wait_training(c: &Cluster) {
    let ok = wait_until(START, || totals(c).1 > 0.0);
    assert!(ok, "the learner updates\n{}", c.logs());
}

#[test]
fn with_delay_and_stalls_steps_and_updates_grow_in_every_10_s_window() {
    let _turn = TURN.lock().unwrap_or_else(|e| e.into_inner());
    // 2.5 ± 1 ms each way: a 5 ± 2 ms round trip; 1 % of chunks stalled ~200 ms.
    let faults = Faults::delayed(Duration::from_micros(2500), Duration::from_micros(1000), 0.01, 13);
    let mut c = Cluster::start("mh-delay", 2, faults, &quick_sets(1));
    wait_training(&c);
    let mut last = totals(&c);
    for w in 0..3 {
        std::thread::sleep(Duration::from_secs(10));
        let now = totals(&c);
        assert!(now.0 > last.0 && now.1 > last.1, "window {w}: {last:?} -> {now:?}\n{}", c.logs());
        last = now;
    }
    let stalled: u64 = c
        .act
        .iter()
        .chain(&c.push)
        .map(|p| p.stats().stalled.load(std::sync::atomic::Ordering::Relaxed))
        .sum();
    assert!(stalled > 0, "the proxies stalled some chunks");
    eprintln!("delay scenario: {last:?} (env steps, updates); {stalled} chunks stalled");
    c.stop();
}

/// Env steps per second of actor `i` over `d` (it must answer /metrics throughout).
fn rate(c: &Cluster, i: usize, d: Duration) -> f64 {
    let a = actor_steps(c, i).expect("actor answers /metrics");
    std::thread::sleep(d);
    let b = actor_steps(c, i).expect("actor answers /metrics");
    (b - a) / d.as_secs_f64()
}

/// The time of day in UTC (`hh:mm:ss.mmm`), as the roles' log lines carry it.
fn utc_now() -> String {
    let t = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap_or_default();
    let (s, ms) = (t.as_secs() % 86_400, t.subsec_millis());
    format!("{:02}:{:02}:{:02}.{ms:03}", s / 3600, s / 60 % 60, s % 60)
}

#[test]
fn a_partitioned_actor_reconnects_by_itself_and_loses_at_most_its_batch_in_flight() {
    let _turn = TURN.lock().unwrap_or_else(|e| e.into_inner());
    let mut c = Cluster::start("mh-part", 2, Faults::none(), &quick_sets(2));
    wait_training(&c);
    let before = rate(&c, 1, Duration::from_secs(8));
    let pid0 = c.roles.iter().find(|r| r.name == "actor0").unwrap().child.id();
    let steps0 = actor_steps(&c, 0).unwrap();

    c.net.link_down("actor0").unwrap();
    let cut = Instant::now();
    let cut_at = utc_now();
    let a1 = actor_steps(&c, 1).unwrap();
    let mut done = updates(&c);
    // The learner never stops: its updates grow in each 5 s of the 15 s partition.
    for w in 0..3 {
        std::thread::sleep(Duration::from_secs(5));
        let now = updates(&c);
        assert!(now > done, "partition window {w}: updates {done} -> {now}\n{}", c.logs());
        done = now;
    }
    c.net.link_up("actor0").unwrap();
    let (healed, healed_at) = (Instant::now(), utc_now());
    let during = (actor_steps(&c, 1).unwrap() - a1) / healed.duration_since(cut).as_secs_f64();

    // The other actor is not slowed (generous: half its rate before, on 2 busy cores).
    assert!(during >= 0.5 * before, "actor1: {before:.0} steps/s before, {during:.0} during\n{}", c.logs());
    // The partitioned actor's own process takes up stepping again, within seconds
    // of the heal (100 env steps: more than it can take between the scrape and the
    // cut, a third of a second at its rate).
    let back = wait_until(Duration::from_secs(90), || actor_steps(&c, 0).is_some_and(|s| s > steps0 + 100.0));
    let stepping_after = healed.elapsed();
    assert!(back, "actor0 steps again after the partition healed\n{}", c.logs());
    assert!(c.exited("actor0").is_none(), "actor0 reconnected without exiting\n{}", c.logs());
    assert_eq!(c.roles.iter().find(|r| r.name == "actor0").unwrap().child.id(), pid0);
    let timeline = c.log_lines("actor0", &["reconnect", "reopen", "broke", "unpolled"]);
    // Generous (the keepalive and the reconnect need a few seconds; 2 busy cores).
    assert!(
        stepping_after < Duration::from_secs(10),
        "actor0 stepped again {stepping_after:?} after the heal (cut {cut_at}, healed {healed_at}):\n{}\n{}",
        timeline.join("\n"),
        c.logs()
    );
    // Everything the actors pushed, also what the partition caught in flight, is
    // sent again on the reopened Push stream: nothing is lost and nothing twice.
    let (pushed, received) = transitions_counted(&mut c);
    let duplicates =
        c.scrape("learner").map(|m| m.sum("roam_learner_duplicate_batches_total", &[])).unwrap_or(-1.0);
    let dropped =
        c.scrape("actor0").map(|m| m.sum("roam_actor_transitions_dropped_total", &[])).unwrap_or(-1.0);
    c.stop();
    eprintln!(
        "partition scenario: actor1 {before:.0} steps/s before, {during:.0} during; link cut {cut_at}, healed \
         {healed_at}, actor0 stepping again {stepping_after:?} after the heal; {pushed} transitions pushed, \
         {received} taken by the learner, {duplicates} duplicate batches dropped, {dropped} dropped by actor0\n{}",
        timeline.join("\n")
    );
    // At most the one batch being pushed (64 transitions) may go; none may come twice.
    assert!(received <= pushed, "{received} taken of {pushed} pushed: some reached the replay twice");
    assert!(
        pushed - received <= 64,
        "{} of {pushed} transitions lost, more than one batch",
        pushed - received
    );
    assert_eq!(dropped, 0.0, "actor0 dropped nothing");
}

/// Freezes the actors (their Act links blackholed, so they stop stepping and
/// pushing), waits for the learner to take in everything that arrived, and counts:
/// (pushed by the actors, taken by the learner).
fn transitions_counted(c: &mut Cluster) -> (u64, u64) {
    for p in &c.act {
        p.set_blackhole(true);
    }
    let received =
        || c.scrape("learner").ok().and_then(|m| m.max("roam_learner_env_steps", &[])).unwrap_or(0.0);
    let pushed = || -> f64 {
        (0..c.actors)
            .map(|i| {
                c.scrape(&format!("actor{i}")).map(|m| m.sum("roam_actor_transitions_pushed_total", &[]))
            })
            .sum::<Result<f64, String>>()
            .expect("every actor answers /metrics")
    };
    let mut last = (received(), pushed());
    // Settled: both counts stay put for 3 s.
    let settled = wait_until(Duration::from_secs(60), || {
        std::thread::sleep(Duration::from_secs(3));
        let now = (received(), pushed());
        std::mem::replace(&mut last, now) == now
    });
    assert!(settled, "the learner took in what arrived: {last:?}\n{}", c.logs());
    let (received, pushed) = (last.0 as u64, last.1 as u64);
    assert!(pushed > 0, "the actors pushed");
    (pushed, received)
}

/// The learner's policy lag (max over 10 samples 1 s apart, once training).
fn policy_lag(c: &Cluster) -> f64 {
    let mut lag: f64 = 0.0;
    for _ in 0..10 {
        std::thread::sleep(Duration::from_secs(1));
        let m = c.scrape("learner").expect("learner /metrics");
        lag = lag.max(m.max("roam_policy_lag", &[]).unwrap_or(0.0));
    }
    lag
}

#[test]
fn a_100_mbit_cap_on_the_learners_link_keeps_the_policy_lag_within_twice_its_uncapped_value() {
    let _turn = TURN.lock().unwrap_or_else(|e| e.into_inner());
    let measure = |tag: &str, cap: bool| {
        let mut c = Cluster::start(tag, 2, Faults::none(), &quick_sets(3));
        if cap {
            c.net.cap("learner", 100).unwrap();
        }
        wait_training(&c);
        std::thread::sleep(Duration::from_secs(5));
        let lag = policy_lag(&c);
        c.stop();
        lag
    };
    let open = measure("mh-lag-open", false);
    let capped = measure("mh-lag-cap", true);
    eprintln!("bandwidth scenario: policy lag {open} versions uncapped, {capped} at 100 Mbit/s");
    // A lag of 0 or 1 version is within noise of either: allow the next whole version.
    assert!(capped <= (2.0 * open).max(open + 1.0), "policy lag {capped} capped vs {open} uncapped");
}

/// The learner's (ingested env steps, updates), or `None` while it does not answer.
fn learner_figures(c: &Cluster) -> Option<(f64, f64)> {
    let m = c.scrape("learner").ok()?;
    Some((m.max("roam_learner_env_steps", &[]).unwrap_or(0.0), m.sum("roam_learner_updates_total", &[])))
}

/// Waits up to `limit` for `done`, restarting every role that exited meanwhile as
/// `up` would (the learner with `--auto-resume`, the others as they were): the test
/// is the monitor of these hosts. Returns whether `done` held, and the restarts.
fn supervise_until(
    c: &mut Cluster,
    limit: Duration,
    mut done: impl FnMut(&Cluster) -> bool,
) -> (bool, Vec<String>) {
    let start = Instant::now();
    let mut restarted = Vec::new();
    while start.elapsed() < limit {
        let names: Vec<String> = c.roles.iter().map(|r| r.name.clone()).collect();
        for name in names {
            if let Some(status) = c.exited(&name) {
                let extra: &[&str] = if name == "learner" { &["--auto-resume"] } else { &[] };
                c.restart(&name, extra);
                restarted.push(format!("{name} ({status})"));
            }
        }
        if done(c) {
            return (true, restarted);
        }
        std::thread::sleep(Duration::from_millis(250));
    }
    (false, restarted)
}

/// Actor `i` has made 100 env steps since `(pid, steps)`: the same process past its
/// count then, or a restarted one (its count starts again) past 100.
fn stepped_since(c: &Cluster, i: usize, (pid, steps): (u32, f64)) -> bool {
    let base = if c.pid(&format!("actor{i}")) == pid { steps } else { 0.0 };
    actor_steps(c, i).is_some_and(|s| s > base + 100.0)
}

/// The learner is up again and has ingested `by` env steps more than `from`.
fn ingests_past(c: &Cluster, from: f64, by: f64) -> bool {
    learner_figures(c).is_some_and(|(steps, _)| steps >= from + by)
}

/// A batch with a NaN reward, sent from the test's host over mutual TLS with the token
/// straight to the learner: refused (the call fails) and counted by reason.
fn a_bad_batch_is_refused_and_counted(c: &Cluster) {
    let count = 4;
    let obs_dim = 24; // the default reduced state: 20 laser bins + 4
    let batch = roam_proto::pb::TransitionBatch {
        actor_id: 0,
        seq: 1,
        obs_dim: obs_dim as u32,
        act_dim: 2,
        count: count as u32,
        obs: vec![0.1; count * obs_dim],
        actions: vec![0.0; count * 2],
        rewards: vec![0.0, f32::NAN, 0.0, 0.0],
        next_obs: vec![0.1; count * obs_dim],
        terminated: vec![false; count],
        truncated: vec![false; count],
        ..Default::default()
    };
    let addr = c.grpc_addr("learner").to_string();
    let sent = GrpcTransitionSink::connect_secured(&addr, Duration::from_secs(10), &c.client_access())
        .and_then(|mut s| s.push(&batch).and_then(|_| s.finish().map(|_| ())));
    assert!(sent.is_err(), "a batch with a NaN reward went through to the learner\n{}", c.logs());
    let non_finite = || {
        c.scrape("learner")
            .map(|m| m.sum("roam_rejected_messages_total", &[("reason", "non_finite")]))
            .unwrap_or(0.0)
    };
    assert!(
        wait_until(Duration::from_secs(30), || non_finite() >= 1.0),
        "the learner counts the non-finite batch\n{}",
        c.logs()
    );
}

#[test]
fn over_mtls_a_bad_batch_is_refused_and_kill_9_of_each_kind_of_role_is_repaired() {
    let _turn = TURN.lock().unwrap_or_else(|e| e.into_inner());
    let mut sets = quick_sets(4);
    // A checkpoint every 200 updates for the learner to resume from.
    sets.push("learner.checkpoint_every=200".into());
    let mut c = Cluster::start_with("mh-kill", 2, Faults::none(), &sets, &["--learner-may-restart"]);
    wait_training(&c);
    a_bad_batch_is_refused_and_counted(&c);
    let limit = Duration::from_secs(150);
    let mut timeline = Vec::new();

    // An actor, then the inference server: restarted, and the learner takes in
    // fresh env steps from the actors again.
    for victim in ["actor1", "inference"] {
        let (from, _) = learner_figures(&c).expect("the learner answers");
        let at_kill: Vec<(u32, f64)> =
            (0..2).map(|i| (c.pid(&format!("actor{i}")), actor_steps(&c, i).unwrap_or(0.0))).collect();
        let pid = c.pid(victim);
        c.kill_9(victim);
        let (ok, restarted) = supervise_until(&mut c, limit, |c| {
            ingests_past(c, from, 1000.0) && (0..2).all(|i| stepped_since(c, i, at_kill[i]))
        });
        assert!(ok, "after kill -9 of {victim} training goes on (restarted: {restarted:?})\n{}", c.logs());
        assert_ne!(c.pid(victim), pid, "{victim} was restarted");
        timeline.push(format!("{victim}: restarted {restarted:?}"));
    }

    // The learner: restarted with --auto-resume, it resumes from its checkpoint.
    let (checkpointed, _) = supervise_until(&mut c, limit, |c| {
        learner_figures(c).is_some_and(|(_, u)| u >= 400.0)
            && c.run_dir.join("run/checkpoints/latest").exists()
    });
    assert!(checkpointed, "the learner makes 400 updates and a checkpoint\n{}", c.logs());
    let (steps_before, updates_before) = learner_figures(&c).expect("the learner answers");
    c.kill_9("learner");
    let mut first_after = None;
    let (ok, restarted) = supervise_until(&mut c, limit, |c| match learner_figures(c) {
        Some((steps, updates)) => {
            first_after.get_or_insert((steps, updates));
            updates > updates_before && steps > steps_before
        }
        None => false,
    });
    assert!(ok, "after kill -9 of the learner training goes on (restarted: {restarted:?})\n{}", c.logs());
    let (steps_resumed, updates_resumed) = first_after.unwrap();
    let at_restart: Vec<(u32, f64)> =
        (0..2).map(|i| (c.pid(&format!("actor{i}")), actor_steps(&c, i).unwrap_or(0.0))).collect();
    let (ok, more) = supervise_until(&mut c, limit, |c| (0..2).all(|i| stepped_since(c, i, at_restart[i])));
    assert!(ok, "both actors step again with the resumed learner (restarted: {more:?})\n{}", c.logs());
    let log = c.log_lines("learner", &["resuming from checkpoint"]);
    assert!(!log.is_empty(), "the new learner resumed from its checkpoint\n{}", c.logs());
    // Resumed, not started over: at most two checkpoint intervals are redone.
    assert!(
        updates_resumed >= updates_before - 400.0 && updates_resumed > 0.0,
        "the resumed learner's updates start at {updates_resumed} (before the kill {updates_before})\n{}",
        c.logs()
    );
    timeline.push(format!(
        "learner: restarted {restarted:?} then {more:?}; before the kill {steps_before} env steps / {updates_before} updates, \
         first seen after {steps_resumed} / {updates_resumed}; {}",
        log.join(" | ")
    ));
    for name in ["learner", "inference", "actor0", "actor1"] {
        let refused = c.log_lines(name, &["credentials refused"]);
        assert!(refused.is_empty(), "{name}: {refused:?}");
    }
    c.stop();
    eprintln!("kill scenario:\n{}", timeline.join("\n"));
}
