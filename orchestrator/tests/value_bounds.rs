//! The bounds every role checks against, for the embedded default configuration:
//! what the default navigation env really produces, through the actor's laser
//! reduction, stays inside them (so no legitimate batch is ever rejected as
//! `out_of_range`), and the poison does not.

use roam_config::Config;
use roam_orchestrator::cmd::roles::{dims, limits};
use roam_proto::pb;
use roam_proto::validate::{RejectReason, check_transition_batch};
use roam_rl::reduction::StateReducer;
use roam_sim::{Env, NavEnv};

/// One transition batch of `steps` random-action steps of the default env, reduced
/// as the actor reduces it.
fn random_batch(cfg: &Config, scene: u32, steps: usize) -> pb::TransitionBatch {
    let d = dims(cfg).unwrap();
    let pool = d.pool.clone().unwrap();
    let mut env = NavEnv::new(roam_sim::NavConfig { scene, ..cfg.env.nav.clone() }).unwrap();
    // A small deterministic generator of actions in [-1, 1] (xorshift).
    let mut state = 0x9e37_79b9_7f4a_7c15u64 ^ scene as u64;
    let mut uniform = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0
    };
    let (mut raw, mut red) = (vec![0f32; d.raw_obs], vec![0f32; d.obs]);
    env.reset(Some(scene as u64), &mut raw);
    pool.reduce(&raw, &mut red);
    let mut b = pb::TransitionBatch { obs_dim: d.obs as u32, act_dim: d.act as u32, ..Default::default() };
    for _ in 0..steps {
        let a: Vec<f32> = (0..d.act).map(|_| uniform()).collect();
        b.obs.extend_from_slice(&red);
        let s = env.step(&a, &mut raw);
        pool.reduce(&raw, &mut red);
        b.actions.extend_from_slice(&a);
        b.rewards.push(s.reward);
        b.next_obs.extend_from_slice(&red);
        b.terminated.push(s.terminated);
        b.truncated.push(s.truncated);
        b.count += 1;
        if s.done() {
            env.reset(None, &mut raw);
            pool.reduce(&raw, &mut red);
        }
    }
    b
}

#[test]
fn the_default_env_stays_inside_the_bounds_the_roles_check() {
    let cfg = Config::load(None, &[]).unwrap();
    let mut l = limits(&cfg, &dims(&cfg).unwrap());
    l.max_transitions = 5000;
    assert!(l.bounds.is_some(), "every role checks values");
    for scene in [1, 2, 3, 4] {
        let b = random_batch(&cfg, scene, 5000);
        check_transition_batch(&b, &l).unwrap_or_else(|e| panic!("scene {scene}: {e}"));
        let mut poison = b.clone();
        poison.rewards[7] = 3.0e38;
        assert_eq!(check_transition_batch(&poison, &l).unwrap_err().reason, RejectReason::OutOfRange);
    }
}
