//! `Pendulum-v1` against values recorded from Gymnasium itself.
//!
//! The fixture `tests/data/pendulum_gymnasium.csv` was written by
//! `tests/data/record_pendulum.py` (Gymnasium and NumPy versions in its header): fixed
//! initial states set through `env.unwrapped.state` and fixed float32 action sequences,
//! including actions outside ±2 (clipping), spins that hit the ±8 rad/s speed clamp and
//! angles far outside (−π, π]. Each episode is replayed with [`Pendulum::set_state`] and
//! every observation, reward and internal state must match.

use roam_sim::{Env, Pendulum};

struct Row {
    episode: u32,
    step: u32,
    action: Option<f32>,
    theta: f64,
    theta_dot: f64,
    obs: [f32; 3],
    reward: Option<f64>,
    terminated: bool,
    truncated: bool,
}

fn parse_fixture() -> Vec<Row> {
    let text = include_str!("data/pendulum_gymnasium.csv");
    let mut rows = Vec::new();
    let mut header_seen = false;
    for (n, line) in text.lines().enumerate() {
        if line.starts_with('#') || line.trim().is_empty() {
            continue;
        }
        if !header_seen {
            assert!(line.starts_with("episode,step,action"), "line {}: unexpected header {line}", n + 1);
            header_seen = true;
            continue;
        }
        let f: Vec<&str> = line.split(',').collect();
        assert_eq!(f.len(), 11, "line {}: {line}", n + 1);
        fn opt(s: &str) -> Option<&str> {
            if s.is_empty() { None } else { Some(s) }
        }
        rows.push(Row {
            episode: f[0].parse().unwrap(),
            step: f[1].parse().unwrap(),
            action: opt(f[2]).map(|s| s.parse().unwrap()),
            theta: f[3].parse().unwrap(),
            theta_dot: f[4].parse().unwrap(),
            obs: [f[5].parse().unwrap(), f[6].parse().unwrap(), f[7].parse().unwrap()],
            reward: opt(f[8]).map(|s| s.parse().unwrap()),
            terminated: f[9] == "1",
            truncated: f[10] == "1",
        });
    }
    rows
}

/// `|a − b| ≤ rel·|b| + abs`.
fn close(a: f64, b: f64, rel: f64, abs: f64) -> bool {
    (a - b).abs() <= rel * b.abs() + abs
}

#[test]
fn pendulum_matches_recorded_gymnasium_episodes() {
    let rows = parse_fixture();
    assert!(rows.len() > 500, "fixture too small: {} rows", rows.len());
    let mut env = Pendulum::default();
    let mut obs = [0f32; 3];
    let (mut episodes, mut clipped, mut clamped) = (0, 0, 0);
    let (mut max_obs_err, mut max_rew_err, mut max_state_err) = (0f64, 0f64, 0f64);
    for row in &rows {
        let ctx = format!("episode {} step {}", row.episode, row.step);
        if row.step == 0 {
            episodes += 1;
            env.set_state(row.theta, row.theta_dot, &mut obs);
        } else {
            let a = row.action.expect("action on a step row");
            clipped += (a.abs() > 2.0) as u32;
            clamped += (row.theta_dot.abs() == 8.0) as u32;
            let step = env.step(&[a], &mut obs);
            let reward = row.reward.expect("reward on a step row");
            max_rew_err = max_rew_err.max((step.reward as f64 - reward).abs() / reward.abs().max(1e-12));
            assert!(
                close(step.reward as f64, reward, 1e-6, 1e-7),
                "{ctx}: reward {} vs {reward}",
                step.reward
            );
            assert_eq!(step.terminated, row.terminated, "{ctx}: terminated");
            // Gymnasium's TimeLimit counts from reset; set_state restarts our counter, and
            // the recorded episodes that truncate start at step 0, so the flags agree.
            assert_eq!(step.truncated, row.truncated, "{ctx}: truncated");
        }
        for (i, (&a, &b)) in obs.iter().zip(&row.obs).enumerate() {
            let (a, b) = (a as f64, b as f64);
            max_obs_err = max_obs_err.max((a - b).abs());
            assert!(close(a, b, 1e-6, 1e-7), "{ctx}: obs[{i}] {a} vs {b}");
        }
        let (th, thd) = env.state();
        max_state_err = max_state_err.max((th - row.theta).abs()).max((thd - row.theta_dot).abs());
        assert!(close(th, row.theta, 1e-12, 1e-12), "{ctx}: theta {th} vs {}", row.theta);
        assert!(close(thd, row.theta_dot, 1e-12, 1e-12), "{ctx}: theta_dot {thd} vs {}", row.theta_dot);
    }
    // The fixture really exercises the edge cases it claims to.
    assert_eq!(episodes, 5);
    assert!(clipped > 50, "only {clipped} clipped actions");
    assert!(clamped > 50, "only {clamped} speed-clamped steps");
    assert!(rows.iter().any(|r| r.truncated), "no truncated step in the fixture");
    eprintln!(
        "max |obs err| {max_obs_err:e}, max rel reward err {max_rew_err:e}, max |state err| {max_state_err:e}"
    );
}
