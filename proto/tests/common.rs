//! Helpers shared by the transport tests: an echo "inference server" loop that answers
//! every request with actions derived from its observations, so tests can check that
//! each answer belongs to its own request.

#![allow(dead_code)]

use std::time::Duration;

use roam_proto::transport::{ObsEndpoint, Ticket};

pub const OBS_DIM: usize = 4;
pub const ACT_DIM: usize = 2;

/// Action `j` of a row = `obs[0] * 10 + j` (identifies the row it came from).
pub fn expected_actions(obs: &[f32], batch: usize) -> Vec<f32> {
    (0..batch).flat_map(|r| (0..ACT_DIM).map(move |j| obs[r * OBS_DIM] * 10.0 + j as f32)).collect()
}

/// Answers `n` requests (batching whatever is waiting) with [`expected_actions`] and version 7.
pub fn echo(ep: &mut dyn ObsEndpoint, n: usize) {
    let mut obs = Vec::new();
    let mut done = 0;
    let deadline = std::time::Instant::now() + Duration::from_secs(20);
    while done < n {
        assert!(std::time::Instant::now() < deadline, "echo server timed out after {done} of {n}");
        obs.clear();
        let mut tickets: Vec<(Ticket, usize)> = Vec::new();
        while let Some(t) = ep.try_next(&mut obs).unwrap() {
            tickets.push((t, obs.len() - t.batch * OBS_DIM));
        }
        if tickets.is_empty() {
            ep.wait(Duration::from_millis(5)).unwrap();
            continue;
        }
        for (t, start) in tickets {
            let a = expected_actions(&obs[start..start + t.batch * OBS_DIM], t.batch);
            ep.respond(t, &a, 7).unwrap();
            done += 1;
        }
    }
}

pub fn obs_rows(batch: usize, tag: f32) -> Vec<f32> {
    (0..batch * OBS_DIM).map(|i| tag + (i / OBS_DIM) as f32 + 0.01 * (i % OBS_DIM) as f32).collect()
}

pub fn transition_batch(actor_id: u32, seq: u64, count: usize) -> roam_proto::pb::TransitionBatch {
    roam_proto::pb::TransitionBatch {
        actor_id,
        seq,
        obs_dim: OBS_DIM as u32,
        act_dim: ACT_DIM as u32,
        count: count as u32,
        policy_version: 3,
        obs: (0..count * OBS_DIM).map(|i| i as f32).collect(),
        actions: (0..count * ACT_DIM).map(|i| -(i as f32)).collect(),
        rewards: (0..count).map(|i| i as f32 * 0.5).collect(),
        next_obs: (0..count * OBS_DIM).map(|i| 1.0 + i as f32).collect(),
        terminated: (0..count).map(|i| i % 3 == 0).collect(),
        truncated: (0..count).map(|i| i % 5 == 0).collect(),
        episodes: vec![roam_proto::pb::EpisodeReport {
            actor_id,
            env_index: 1,
            episode_return: -12.5,
            length: 200,
            outcome: roam_proto::pb::EpisodeOutcome::Success as i32,
            policy_version: 3,
        }],
        incarnation: 0,
        steps: Vec::new(),
    }
}

pub fn limits() -> roam_proto::validate::Limits {
    roam_proto::validate::Limits::new(OBS_DIM, ACT_DIM)
}
