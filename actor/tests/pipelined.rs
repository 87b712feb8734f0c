//! Pipelined inference (`actor.inflight_groups`): an actor whose envs are split into
//! groups, each group's request in flight while the others step, produces exactly the
//! transitions of the one-round-trip actor (same envs, same deterministic policy), in
//! the same order per env; several requests really are in flight; answers are taken
//! by their seq even when they come back in another order; and a served action
//! outside [-1, 1] still fails the actor. With n-step returns (`replay.n_step`), with
//! and without groups, the actor ships exactly each env's one-step stream turned into
//! n-step transitions (`roam_rl::nstep`), its last steps included when it stops.
//! Fake transport ends around real Pendulum envs.

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};

use roam_actor::{ActorConfig, ActorError, ActorParams};
use roam_proto::pb;
use roam_proto::transport::{
    ActReply, ActionClient, CancellationToken, PipelinedActions, TransitionSink, TransportError,
};
use roam_sim::Pendulum;
use roam_telemetry::{ActorMetrics, Registry};

/// A deterministic policy of the observation row (Pendulum: 3 floats → 1 action).
fn policy(row: &[f32]) -> f32 {
    (-0.8 * row[2] + 0.3 * row[0]).clamp(-1.0, 1.0)
}

/// Answers with [`policy`]; pipelined, it keeps every request until it is received.
#[derive(Default)]
struct Fake {
    seq: u64,
    held: BTreeMap<u64, Vec<f32>>,
    most_in_flight: Arc<Mutex<usize>>,
    /// Serve this (out-of-range) value from this request on.
    bad_from: Option<u64>,
}

impl Fake {
    fn answer(&self, seq: u64, obs: &[f32], actions: &mut [f32]) {
        for (a, row) in actions.iter_mut().zip(obs.chunks_exact(3)) {
            *a = if self.bad_from.is_some_and(|b| seq >= b) { 2.0 } else { policy(row) };
        }
    }
}

impl ActionClient for Fake {
    fn act(&mut self, obs: &[f32], _batch: usize, actions: &mut [f32]) -> Result<ActReply, TransportError> {
        self.seq += 1;
        self.answer(self.seq, obs, actions);
        Ok(ActReply { seq: self.seq, policy_version: 1 })
    }

    fn pipelined(&mut self) -> Option<&mut dyn PipelinedActions> {
        Some(self)
    }
}

impl PipelinedActions for Fake {
    fn submit(&mut self, obs: &[f32], _batch: usize) -> Result<u64, TransportError> {
        self.seq += 1;
        self.held.insert(self.seq, obs.to_vec());
        let mut most = self.most_in_flight.lock().unwrap();
        *most = (*most).max(self.held.len());
        Ok(self.seq)
    }

    fn receive(&mut self, seq: u64, actions: &mut [f32]) -> Result<ActReply, TransportError> {
        let obs = self.held.remove(&seq).ok_or_else(|| TransportError::Local(format!("{seq} not held")))?;
        self.answer(seq, &obs, actions);
        Ok(ActReply { seq, policy_version: 1 })
    }

    fn in_flight(&self) -> usize {
        self.held.len()
    }
}

/// Every transition row pushed: (obs, action, reward, next_obs).
#[derive(Clone, Default)]
struct Recorder(Arc<Mutex<Vec<pb::TransitionBatch>>>);

impl TransitionSink for Recorder {
    fn push(&mut self, batch: &pb::TransitionBatch) -> Result<(), TransportError> {
        self.0.lock().unwrap().push(batch.clone());
        Ok(())
    }

    fn finish(&mut self) -> Result<pb::PushSummary, TransportError> {
        Ok(pb::PushSummary::default())
    }
}

const ENVS: usize = 6;
const GAMMA: f32 = 0.9;

fn run(groups: usize, client: Fake, sink: Recorder) -> Result<roam_actor::ActorReport, ActorError> {
    run_with(groups, 1, Pendulum::default, client, sink)
}

fn run_with(
    groups: usize,
    n_step: usize,
    env: impl Fn() -> Pendulum,
    client: Fake,
    sink: Recorder,
) -> Result<roam_actor::ActorReport, ActorError> {
    let params = ActorParams {
        actor: ActorConfig {
            envs: ENVS,
            push_batch: 16,
            inflight_groups: groups,
            noise_sigma: 0.0,
            ..Default::default()
        },
        id: 0,
        actors: 1,
        random_steps: 12,
        seed: 9,
        max_steps: 600,
        exploration: Default::default(),
        start_episodes: 0,
        learner_may_restart: false,
        n_step,
        gamma: GAMMA,
    };
    let envs = (0..ENVS).map(|_| env()).collect();
    let metrics = ActorMetrics::register(&mut Registry::default());
    roam_actor::run(&params, envs, None, Box::new(client), Box::new(sink), metrics, CancellationToken::new())
}

/// Per env, its transitions in order: (obs, action, reward, next_obs) rows.
fn per_env(batches: &[pb::TransitionBatch], groups: &[std::ops::Range<usize>]) -> Vec<Vec<Vec<f32>>> {
    let mut rows: Vec<Vec<f32>> = Vec::new();
    for b in batches {
        for i in 0..b.count as usize {
            let mut r = b.obs[i * 3..(i + 1) * 3].to_vec();
            r.extend([b.actions[i], b.rewards[i]]);
            r.extend(&b.next_obs[i * 3..(i + 1) * 3]);
            rows.push(r);
        }
    }
    // Rows come group by group in turn, each group its envs in order.
    let mut out = vec![Vec::new(); ENVS];
    let order: Vec<usize> = groups.iter().flat_map(|g| g.clone()).collect();
    for (n, r) in rows.into_iter().enumerate() {
        out[order[n % ENVS]].push(r);
    }
    out
}

#[test]
fn grouped_inference_gives_each_env_the_same_transitions_in_the_same_order() {
    let one = Recorder::default();
    run(1, Fake::default(), one.clone()).unwrap();
    let all = roam_actor::actor::env_groups(ENVS, 1);
    let want = per_env(&one.0.lock().unwrap(), &all);
    for groups in [2, 3] {
        let rec = Recorder::default();
        let most = Arc::new(Mutex::new(0));
        let r =
            run(groups, Fake { most_in_flight: most.clone(), ..Default::default() }, rec.clone()).unwrap();
        assert_eq!(r.env_steps, 600);
        assert_eq!(*most.lock().unwrap(), groups, "every group's request was in flight at once");
        let got = per_env(&rec.0.lock().unwrap(), &roam_actor::actor::env_groups(ENVS, groups));
        for e in 0..ENVS {
            let n = got[e].len().min(want[e].len());
            assert!(n >= 80, "env {e}: {n} transitions compared");
            assert_eq!(got[e][..n], want[e][..n], "env {e} with {groups} groups");
        }
    }
}

#[test]
fn an_out_of_range_served_action_fails_a_pipelined_actor() {
    let fake = Fake { bad_from: Some(20), ..Default::default() };
    let err = run(2, fake, Recorder::default()).unwrap_err();
    assert!(
        matches!(&err, ActorError::Transport(TransportError::Rejected(_))),
        "a served action of 2.0 fails the actor: {err}"
    );
}

#[test]
fn groups_split_the_envs_evenly_and_contiguously() {
    use roam_actor::actor::env_groups;
    assert_eq!(env_groups(4, 1), vec![0..4]);
    assert_eq!(env_groups(4, 2), vec![0..2, 2..4]);
    assert_eq!(env_groups(5, 2), vec![0..2, 2..5]);
    assert_eq!(env_groups(6, 4), vec![0..1, 1..3, 3..4, 4..6]);
}

/// Every transition shipped, as (obs, action, reward, next_obs, terminated, truncated,
/// steps), sorted by the observation's bits (each is distinct).
type Row = (Vec<u32>, u32, f32, Vec<u32>, bool, bool, u32);

fn rows_of(batches: &[pb::TransitionBatch]) -> Vec<Row> {
    let bits = |x: &[f32]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
    let mut rows: Vec<Row> = batches
        .iter()
        .flat_map(|b| {
            (0..b.count as usize).map(move |i| {
                let steps = b.steps.get(i).copied().unwrap_or(1);
                let (o, n) = (&b.obs[i * 3..(i + 1) * 3], &b.next_obs[i * 3..(i + 1) * 3]);
                (
                    bits(o),
                    b.actions[i].to_bits(),
                    b.rewards[i],
                    bits(n),
                    b.terminated[i],
                    b.truncated[i],
                    steps,
                )
            })
        })
        .collect();
    rows.sort_by(|a, b| a.0.cmp(&b.0));
    rows
}

#[test]
fn n_step_transitions_are_each_envs_one_step_stream_accumulated() {
    // Episodes of 30 steps: each env (100 steps) times out three times and stops mid-episode.
    let short = || Pendulum::new(roam_sim::PendulumConfig { max_episode_steps: 30, ..Default::default() });
    let one = Recorder::default();
    run_with(1, 1, short, Fake::default(), one.clone()).unwrap();
    let one = one.0.lock().unwrap().clone();
    assert!(one.iter().all(|b| b.steps.is_empty()), "one-step batches carry no step counts");
    // The reference: each env's one-step stream through the accumulator.
    let per = per_env(&one, &roam_actor::actor::env_groups(ENVS, 1));
    let flags: Vec<(bool, bool)> =
        one.iter().flat_map(|b| b.terminated.iter().copied().zip(b.truncated.clone())).collect();
    let mut acc = roam_rl::nstep::NStep::new(3, GAMMA, ENVS, 3, 1);
    let mut want = pb::TransitionBatch::default();
    for (t, &(term, trunc)) in flags.iter().enumerate() {
        let (e, k) = (t % ENVS, t / ENVS);
        let r = &per[e][k];
        acc.push(e, &r[..3], &r[3..4], r[4], &r[5..8], term, trunc, |x, tr| {
            roam_actor::actor::add_transition(&mut want, x, tr)
        });
    }
    assert_eq!(flags.iter().filter(|f| f.1).count(), 3 * ENVS, "three timeouts per env");
    acc.flush_all(|x, tr| roam_actor::actor::add_transition(&mut want, x, tr));
    let want = rows_of(&[want]);
    assert_eq!(want.len(), 600, "every env step, once");
    for groups in [1, 2] {
        let rec = Recorder::default();
        let r = run_with(groups, 3, short, Fake::default(), rec.clone()).unwrap();
        assert_eq!((r.env_steps, r.transitions), (600, 600), "{groups} groups: the tails were shipped");
        let got = rows_of(&rec.0.lock().unwrap());
        assert_eq!(got, want, "{groups} groups");
        let by_steps = |m| got.iter().filter(|r| r.6 == m).count();
        assert_eq!((by_steps(1), by_steps(2)), (4 * ENVS, 4 * ENVS), "two short tails per episode");
    }
}
