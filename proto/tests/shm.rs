//! iceoryx2 shared-memory transport: round trips, rejections, transitions, weights,
//! and that nothing is left in /dev/shm or the iceoryx2 root path afterwards. Each
//! test uses its own file prefix and root path so leftovers are attributable.

mod common;

use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};

use common::*;
use roam_proto::shm::ShmConfig;
use roam_proto::transport::shm::ShmLinks;
use roam_proto::transport::{
    ActionClient, TransitionSink, TransitionSource, TransportError, WeightsPublisher, WeightsSource,
};
use roam_proto::validate::{RejectCounters, RejectReason};

fn links(test: &str) -> (ShmLinks, String, String) {
    let prefix = format!("roamt{}{}_", std::process::id(), test);
    let root = format!("/tmp/roam-shm-test-{}-{test}/", std::process::id());
    let cfg =
        ShmConfig { run: format!("t{test}"), prefix: Some(prefix.clone()), root_path: Some(root.clone()) };
    let mut l = ShmLinks::new(cfg, limits());
    l.timeout = Duration::from_secs(10);
    (l, prefix, root)
}

/// Files (not directories) under `dir`, recursively.
/// After every port and node is gone: release the domain, then nothing may be left.
fn assert_clean(links: &ShmLinks, prefix: &str, root: &str) {
    assert!(roam_proto::shm::release_domain(&links.cfg).unwrap(), "a node of the domain is still listed");
    assert_eq!(shm_files(prefix), Vec::<String>::new(), "stale segments in /dev/shm");
    assert_eq!(files_under(Path::new(root)), Vec::<String>::new(), "stale files under {root}");
    let _ = std::fs::remove_dir_all(root);
}

fn files_under(dir: &Path) -> Vec<String> {
    let mut out = Vec::new();
    if let Ok(rd) = std::fs::read_dir(dir) {
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                out.extend(files_under(&p));
            } else {
                out.push(p.display().to_string());
            }
        }
    }
    out
}

fn shm_files(prefix: &str) -> Vec<String> {
    std::fs::read_dir("/dev/shm")
        .map(|rd| {
            rd.flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.starts_with(prefix))
                .collect()
        })
        .unwrap_or_default()
}

#[test]
fn act_round_trip_rejection_and_cleanup() {
    let (links, prefix, root) = links("act");
    let counters = Arc::new(RejectCounters::default());
    {
        let mut ep = links.obs_endpoint(counters.clone()).unwrap();
        let clients: Vec<_> = (0..2).map(|id| links.action_client(id).unwrap()).collect();
        assert!(!shm_files(&prefix).is_empty(), "the test must see the segments it cleans up");
        let server = std::thread::spawn(move || {
            echo(&mut ep, 2 * 25 + 1);
            ep
        });
        let actors: Vec<_> = clients
            .into_iter()
            .enumerate()
            .map(|(id, mut c)| {
                std::thread::spawn(move || {
                    for k in 0..25 {
                        let batch = 1 + (k % 16);
                        let obs = obs_rows(batch, (id * 100 + k) as f32);
                        let mut a = vec![0.0; batch * ACT_DIM];
                        let r = c.act(&obs, batch, &mut a).unwrap();
                        assert_eq!((r.seq, r.policy_version), (k as u64 + 1, 7));
                        assert_eq!(a, expected_actions(&obs, batch));
                    }
                    c
                })
            })
            .collect();
        let mut clients: Vec<_> = actors.into_iter().map(|a| a.join().unwrap()).collect();
        // A non-finite observation is answered with a rejection, not with actions.
        let mut bad = obs_rows(1, 0.0);
        bad[0] = f32::NAN;
        match clients[0].act(&bad, 1, &mut [0.0; ACT_DIM]) {
            Err(TransportError::Rejected(r)) => assert_eq!(r.reason, RejectReason::NonFinite),
            other => panic!("expected a rejection, got {other:?}"),
        }
        // And the client still works afterwards.
        let obs = obs_rows(1, 9.0);
        let mut a = vec![0.0; ACT_DIM];
        clients[0].act(&obs, 1, &mut a).unwrap();
        assert_eq!(a, expected_actions(&obs, 1));
        drop(server.join().unwrap());
        assert_eq!(counters.get(RejectReason::NonFinite), 1);
    }
    assert_clean(&links, &prefix, &root);
}

#[test]
fn act_without_a_server_is_an_error_not_a_hang() {
    let (mut links, prefix, root) = links("noserver");
    links.timeout = Duration::from_millis(200);
    {
        let mut c = links.action_client(0).unwrap();
        match c.act(&obs_rows(1, 0.0), 1, &mut [0.0; ACT_DIM]) {
            Err(TransportError::Unavailable { .. }) => {}
            other => panic!("expected Unavailable, got {other:?}"),
        }
    }
    assert_clean(&links, &prefix, &root);
}

#[test]
fn transitions_flow_with_back_pressure_and_validation() {
    let (mut links, prefix, root) = links("tx");
    links.transitions_queue = 2;
    let counters = Arc::new(RejectCounters::default());
    {
        let mut src = links.transition_source(counters.clone()).unwrap();
        let mut sink = links.transition_sink(3).unwrap();
        let pusher = std::thread::spawn(move || {
            for seq in 1..=6 {
                sink.push(&transition_batch(3, seq, 5)).unwrap();
            }
            // Not finite: the learner must never see it.
            let mut bad = transition_batch(3, 7, 5);
            bad.actions[0] = f32::INFINITY;
            sink.push(&bad).unwrap();
            sink.push(&transition_batch(3, 8, 1)).unwrap();
            sink.finish().unwrap()
        });
        let mut got = Vec::new();
        while got.len() < 7 {
            let b = src.recv_timeout(Duration::from_secs(10)).unwrap().expect("a batch within 10 s");
            if got.is_empty() {
                assert_eq!(b, transition_batch(3, 1, 5));
            }
            got.push(b.seq);
        }
        assert_eq!(got, vec![1, 2, 3, 4, 5, 6, 8]);
        assert_eq!(pusher.join().unwrap().batches, 8);
        assert_eq!(counters.get(RejectReason::NonFinite), 1);
    }
    assert_clean(&links, &prefix, &root);
}

#[test]
fn weights_late_subscriber_gets_the_latest_version() {
    let (links, prefix, root) = links("w");
    let counters = Arc::new(RejectCounters::default());
    {
        let mut publisher = links.weights_publisher().unwrap();
        let mut src = links.weights_source(counters.clone()).unwrap();
        publisher.publish(1, &vec![1.0; 70_000]).unwrap();
        publisher.publish(2, &vec![2.0; 70_000]).unwrap();
        let w = src.recv_timeout(Duration::from_secs(5)).unwrap().expect("weights");
        assert_eq!(w.version, 2);
        assert!(w.flat.iter().all(|&x| x == 2.0));
        let mut late = links.weights_source(counters.clone()).unwrap();
        publisher.tick().unwrap();
        let w = late.recv_timeout(Duration::from_secs(5)).unwrap().expect("history for a late subscriber");
        assert_eq!(w.version, 2);
        publisher.publish(3, &[f32::NAN; 4]).unwrap();
        assert!(src.recv_timeout(Duration::from_secs(5)).is_err());
        assert_eq!(counters.get(RejectReason::NonFinite), 1);
    }
    assert_clean(&links, &prefix, &root);
}

#[test]
fn segments_of_a_killed_role_are_removed() {
    let (links, prefix, root) = links("killed");
    // A helper binary of this package (tests/helpers/shm_dying_role.rs), not a test.
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_roam-test-shm-dying-role"))
        .arg(serde_json::to_string(&links.cfg).unwrap())
        .stdout(std::process::Stdio::null())
        .status()
        .unwrap();
    // Aborted by a signal (no exit code), not a usage or open error (exit 2, 3).
    assert_eq!(status.code(), None, "the child was meant to abort: {status}");
    assert!(shm_files(&prefix).len() > 1, "the dead child must have left segments behind");
    roam_proto::shm::cleanup_dead_nodes(&links.cfg).unwrap();
    assert_clean(&links, &prefix, &root);
}

#[test]
fn many_actors_share_one_server() {
    let (links, prefix, root) = links("many");
    let counters = Arc::new(RejectCounters::default());
    {
        let mut ep = links.obs_endpoint(counters.clone()).unwrap();
        // More clients than iceoryx2's default service limits allow.
        let clients: Vec<_> = (0..24).map(|id| links.action_client(id).unwrap()).collect();
        let server = std::thread::spawn(move || {
            echo(&mut ep, 24 * 3);
            ep
        });
        let actors: Vec<_> = clients
            .into_iter()
            .enumerate()
            .map(|(id, mut c)| {
                std::thread::spawn(move || {
                    for k in 0..3 {
                        let obs = obs_rows(2, (id * 10 + k) as f32);
                        let mut a = vec![0.0; 2 * ACT_DIM];
                        c.act(&obs, 2, &mut a).unwrap();
                        assert_eq!(a, expected_actions(&obs, 2));
                    }
                })
            })
            .collect();
        let ep = server.join().unwrap();
        for a in actors {
            a.join().unwrap();
        }
        drop(ep);
    }
    assert_clean(&links, &prefix, &root);
}

#[test]
fn actor_client_survives_an_inference_server_restart() {
    let (links, prefix, root) = links("restart");
    let counters = Arc::new(RejectCounters::default());
    {
        let mut c = links.action_client(0).unwrap();
        for round in 0..2 {
            let mut ep = links.obs_endpoint(counters.clone()).unwrap();
            let server = std::thread::spawn(move || {
                echo(&mut ep, 1);
                ep
            });
            let obs = obs_rows(1, round as f32);
            let mut a = vec![0.0; ACT_DIM];
            c.act(&obs, 1, &mut a).unwrap();
            assert_eq!(a, expected_actions(&obs, 1));
            drop(server.join().unwrap()); // the server goes away; the next round starts a new one
        }
    }
    assert_clean(&links, &prefix, &root);
}

#[test]
fn actor_waits_for_a_server_that_comes_up_late() {
    let (links, prefix, root) = links("late");
    let counters = Arc::new(RejectCounters::default());
    {
        let mut c = links.action_client(0).unwrap();
        let links2 = ShmLinks::new(links.cfg.clone(), limits());
        let server = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(50));
            let mut ep = links2.obs_endpoint(counters).unwrap();
            echo(&mut ep, 1);
            ep
        });
        let obs = obs_rows(1, 3.0);
        let mut a = vec![0.0; ACT_DIM];
        c.act(&obs, 1, &mut a).unwrap();
        assert_eq!(a, expected_actions(&obs, 1));
        drop(server.join().unwrap());
    }
    assert_clean(&links, &prefix, &root);
}

/// Two actors that always have a batch ready and a learner that is the bottleneck:
/// both get through in about equal shares (iceoryx2's receive alone would always
/// pick the first connection and starve the second: [60, 0]). Counting starts only
/// once both actors have filled their queues, and the bound (a quarter each) leaves
/// room for a pusher thread descheduled for a while on 2 busy cores.
#[test]
fn a_slow_learner_reads_every_actor_fairly() {
    use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
    let (mut links, prefix, root) = links("fair");
    links.transitions_queue = 2;
    let counters = Arc::new(RejectCounters::default());
    {
        let mut src = links.transition_source(counters.clone()).unwrap();
        let stop = Arc::new(AtomicBool::new(false));
        let pushed: Arc<[AtomicUsize; 2]> = Arc::new([AtomicUsize::new(0), AtomicUsize::new(0)]);
        let pushers: Vec<_> = [0u32, 1]
            .into_iter()
            .map(|id| {
                let mut sink = links.transition_sink(id).unwrap();
                let (stop, pushed) = (stop.clone(), pushed.clone());
                std::thread::spawn(move || {
                    let mut seq = 1;
                    while !stop.load(Ordering::Relaxed) {
                        match sink.push(&transition_batch(id, seq, 4)) {
                            Ok(()) => {
                                seq += 1;
                                pushed[id as usize].fetch_add(1, Ordering::Relaxed);
                            }
                            Err(TransportError::Timeout { .. }) => {}
                            Err(e) => panic!("actor {id}: {e}"),
                        }
                    }
                })
            })
            .collect();
        // Both queues full before the learner starts reading.
        let saturated = Instant::now();
        while pushed.iter().any(|n| n.load(Ordering::Relaxed) < 2) {
            assert!(saturated.elapsed() < Duration::from_secs(10), "both actors push within 10 s");
            std::thread::sleep(Duration::from_millis(1));
        }
        let mut per_actor = [0usize; 2];
        for _ in 0..60 {
            let b = src.recv_timeout(Duration::from_secs(10)).unwrap().expect("a batch within 10 s");
            per_actor[b.actor_id as usize] += 1;
            // The learner is slower than the actors: their queues are always full.
            std::thread::sleep(Duration::from_millis(5));
        }
        stop.store(true, Ordering::Relaxed);
        // Let the blocked pushers see `stop`: keep reading until both have exited.
        while pushers.iter().any(|p| !p.is_finished()) {
            let _ = src.recv_timeout(Duration::from_millis(10)).unwrap();
        }
        for p in pushers {
            p.join().unwrap();
        }
        assert!(per_actor.iter().all(|&n| n >= 15), "both actors' batches reach the learner: {per_actor:?}");
    }
    assert_clean(&links, &prefix, &root);
}
