//! Loading, layering and the errors of [`Config::load`].

use super::*;
use roam_rl::ddpg::DdpgConfig;
use roam_rl::ddqn::DdqnConfig;
use roam_rl::td3::Td3Config;
use std::path::PathBuf;

/// A scratch directory for config files, removed on drop.
struct Scratch(roam_tests::TempDir);

impl Scratch {
    fn new(tag: &str) -> Self {
        Scratch(roam_tests::tempdir(&format!("cfg-{tag}")))
    }

    fn file(&self, name: &str, text: &str) -> PathBuf {
        let p = self.0.path().join(name);
        std::fs::write(&p, text).unwrap();
        p
    }
}

fn set_err(sets: &[&str]) -> String {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    Config::load(None, &sets).unwrap_err().to_string()
}

#[test]
fn default_loads_and_reads_back_through_the_checked_loader() {
    let c = Config::load(None, &[]).unwrap();
    // The algorithms' own defaults, with the embedded config's 64×64 networks, two
    // threads per update, TD3's 128-row batches at lr 1e-3 and layer-normalised critics
    // (the service's speed settings).
    let (hidden, threads) = (vec![64, 64], 2);
    let (lr, critic_layer_norm) = (1e-3, true);
    let td3 = Td3Config {
        hidden: hidden.clone(),
        threads,
        batch_size: 128,
        actor_lr: lr,
        critic_lr: lr,
        critic_layer_norm,
        ..Td3Config::default()
    };
    assert_eq!(c.algo.td3, td3);
    assert_eq!(c.algo.ddqn, DdqnConfig { hidden: hidden.clone(), threads, ..DdqnConfig::default() });
    assert_eq!(c.algo.ddpg, DdpgConfig { hidden, threads, ..DdpgConfig::default() });
    let dir = Scratch::new("back");
    let p = dir.file("resolved.toml", &c.to_toml().unwrap());
    assert_eq!(Config::load(Some(&p), &[]).unwrap(), c);
}

#[test]
fn a_renamed_or_removed_key_is_an_error_that_names_what_to_do() {
    let dir = Scratch::new("old");
    // What run directories before `[auth]` hold.
    let p = dir.file("config.toml", "[metrics]\naddr = \"127.0.0.1:9464\"\ntoken_env = \"\"\n");
    let e = Config::load(Some(&p), &[]).unwrap_err().to_string();
    assert_eq!(e, format!("{}: `metrics.token_env` was renamed to `auth.token_env`", p.display()));
    let e = set_err(&["learner.ingest_threads=2"]);
    assert!(e.starts_with("--set learner.ingest_threads=2: `learner.ingest_threads` was removed"), "{e}");
}

#[test]
fn set_overrides_and_errors_name_the_origin_key_value_and_allowed() {
    let c = Config::load(None, &["algo.td3.actor_lr=1e-3".into(), "network.hidden=[32, 32]".into()]).unwrap();
    assert_eq!((c.algo.td3.actor_lr, c.algo.td3.hidden.as_slice()), (1e-3, &[32, 32][..]));
    let e = set_err(&["algo.td3.actor_lrr=1"]);
    assert_eq!(
        e,
        "unknown key `algo.td3.actor_lrr` in --set algo.td3.actor_lrr=1; did you mean `algo.td3.actor_lr`?"
    );
    let e = set_err(&["algo.td3.gamma=1.5"]);
    assert_eq!(e, "--set algo.td3.gamma=1.5: `algo.td3.gamma` = 1.5; allowed: [0, 1]");
    let e = set_err(&["algo.kind=sac"]);
    assert!(e.starts_with("--set algo.kind=sac: `algo.kind` = \"sac\": unknown variant `sac`"), "{e}");
    assert!(e.contains("td3"), "{e}");
    let e = set_err(&["algo.td3.hidden=[3]"]);
    assert!(e.contains("`algo.td3.hidden` is set through `network.hidden`"), "{e}");
    let e = set_err(&["replay.error_buffer=0.5"]);
    assert!(e.starts_with("--set replay.error_buffer=0.5: `replay.error_buffer` = 0.5"), "{e}");
    let e = set_err(&["learner.publish_evry=3"]);
    assert!(e.ends_with("did you mean `learner.publish_every`?"), "{e}");
    let e = set_err(&["up.actorz=3"]);
    assert!(e.ends_with("did you mean `up.actors`?"), "{e}");
    let e = set_err(&["metrics.addr=nowhere"]);
    assert!(e.contains("`metrics.addr` = \"nowhere\""), "{e}");
    let e = set_err(&["learner.publish_every=0"]);
    assert!(e.contains("`learner.publish_every` = 0; allowed: 1..=1000000"), "{e}");
    let e = set_err(&["transport.timeout_msx=1"]);
    assert!(e.ends_with("did you mean `transport.timeout_ms`?"), "{e}");
    let e = set_err(&["actor.noise_sigmaa=1"]);
    assert!(e.ends_with("did you mean `actor.noise_sigma`?"), "{e}");
    let e = set_err(&["algo.noise_anneal.final_scale=0"]);
    assert!(e.contains("`algo.noise_anneal.final_scale` = 0; allowed: in (0, 1]"), "{e}");
    let e = set_err(&["algo.noise_anneal.from_episode=5"]);
    assert!(e.contains("`algo.noise_anneal.to_episode` = 0; allowed: >= from_episode (5)"), "{e}");
    let e = set_err(&["algo.kind=\"ddqn\"", "algo.noise_anneal.final_scale=0.5"]);
    assert!(e.contains("algo.kind = ddqn"), "{e}");
}

#[test]
fn critic_layer_norm_is_per_algorithm() {
    let c = Config::load(None, &[]).unwrap();
    assert!(c.algo.td3.critic_layer_norm && !c.algo.ddpg.critic_layer_norm);
    let sets = ["algo.td3.critic_layer_norm=false".into(), "algo.ddpg.critic_layer_norm=true".into()];
    let c = Config::load(None, &sets).unwrap();
    assert!(!c.algo.td3.critic_layer_norm && c.algo.ddpg.critic_layer_norm);
    // Double DQN has no such key: its Q-network is the acting network.
    let e = set_err(&["algo.ddqn.critic_layer_norm=true"]);
    assert!(e.contains("unknown key `algo.ddqn.critic_layer_norm`"), "{e}");
}

#[test]
fn file_layer_is_checked_and_named() {
    let dir = Scratch::new("file");
    let p = dir.file("c.toml", "[run]\nsteps = 5000\n[algo.ddqn]\nbins = 3\n");
    let c = Config::load(Some(&p), &[]).unwrap();
    assert_eq!((c.run.steps, c.algo.ddqn.bins, c.run.eval_episodes), (5000, 3, 10));
    std::fs::write(&p, "[runn]\nsteps = 500\n").unwrap();
    let e = Config::load(Some(&p), &[]).unwrap_err().to_string();
    assert_eq!(e, format!("unknown key `runn` in {}; did you mean `run`?", p.display()));
    std::fs::write(&p, "[run]\nsteps = \"many\"\n").unwrap();
    let e = Config::load(Some(&p), &[]).unwrap_err().to_string();
    assert!(e.contains("`run.steps` = \"many\": expected an integer"), "{e}");
    std::fs::write(&p, "[env]\nkind = \"tracking\"\n[env.tracking]\nepisode_time = 30.0\n").unwrap();
    let c = Config::load(Some(&p), &[]).unwrap();
    assert_eq!((c.env.kind, c.env.tracking.episode_time), (EnvKind::Tracking, 30.0));
    std::fs::write(&p, "[env]\nkind = \"nav\"\nscene = 3\nlaser_bins = 20\n[env.nav]\nbeams = 80\n").unwrap();
    let c = Config::load(Some(&p), &[]).unwrap();
    assert_eq!((c.env.nav.scene, c.laser_beams()), (3, 80));
    let e = Config::load(Some(&p), &["env.laser_bins=81".into()]).unwrap_err().to_string();
    assert!(e.starts_with("--set env.laser_bins=81: `env.laser_bins` = 81") && e.contains("(80"), "{e}");
    let e = Config::load(Some(&p), &["env.nav.beams=0".into()]).unwrap_err().to_string();
    assert!(e.starts_with("--set env.nav.beams=0: `env.nav.beams` = 0"), "{e}");
    std::fs::write(&p, "[env.tracking]\nepisode_tim = 30.0\n").unwrap();
    let e = Config::load(Some(&p), &[]).unwrap_err().to_string();
    assert_eq!(
        e,
        format!(
            "unknown key `env.tracking.episode_tim` in {}; did you mean `env.tracking.episode_time`?",
            p.display()
        )
    );
    std::fs::write(&p, "[env]\nkind = \"tracking\"\n[env.tracking.robot]\nmass = -1.0\n").unwrap();
    let e = Config::load(Some(&p), &[]).unwrap_err().to_string();
    assert!(e.starts_with(&format!("{}: `env.tracking.robot.mass` = -1", p.display())), "{e}");
}

#[test]
fn service_sections() {
    let c = Config::load(None, &[]).unwrap();
    assert_eq!((c.env.kind, c.env.scene, c.laser_bins(), c.up.actors), (EnvKind::Nav, 2, 20, 2));
    assert_eq!(c.transport.kind, roam_proto::transport::TransportKind::Grpc);
    assert_eq!(c.transport.transitions_queue, 4);
    assert_eq!(c.learner, roam_learner::LearnerConfig::default());
    assert_eq!(c.actor, roam_actor::ActorConfig::default());
    let sets = ["transport.kind=shm".into(), "learner.publish_every=7".into(), "actor.envs=2".into()];
    let c = Config::load(None, &sets).unwrap();
    assert_eq!(c.transport.kind, roam_proto::transport::TransportKind::Shm);
    assert_eq!((c.learner.publish_every, c.actor.envs), (7, 2));
    let c = Config::load(None, &["transport.act=\"shm\"".into()]).unwrap();
    assert_eq!(c.transport.act, Some(roam_proto::transport::TransportKind::Shm));
}

/// The snapshot `up` writes (with the per-run `transport.shm.prefix`, a key the
/// embedded default leaves out) loads again: that is what every child reads.
#[test]
fn the_resolved_snapshot_with_an_shm_prefix_loads_again() {
    let mut c = Config::load(None, &["run.seed=7".into()]).unwrap();
    c.transport.shm.run = "up123".into();
    c.transport.shm.prefix = Some("up123_".into());
    let dir = Scratch::new("snapshot");
    let path = dir.file("config.toml", &c.to_toml().unwrap());
    let back = Config::load(Some(&path), &[]).unwrap();
    assert_eq!(back.transport.shm.prefix.as_deref(), Some("up123_"));
    assert_eq!(back.run.seed, 7);
}

#[test]
fn more_envs_per_actor_than_an_shm_frame_has_episode_slots_is_refused_over_shm_only() {
    let e = set_err(&["transport.kind=\"shm\"", "actor.envs=32"]);
    assert!(e.contains("actor.envs") && e.contains("32") && e.contains("<= 16"), "{e}");
    let e = set_err(&["transport.transitions=\"shm\"", "actor.envs=17"]);
    assert!(e.contains("actor.envs") && e.contains("17"), "{e}");
    assert!(Config::load(None, &["transport.kind=\"shm\"".into(), "actor.envs=16".into()]).is_ok());
    let grpc = Config::load(None, &["transport.kind=\"grpc\"".into(), "actor.envs=128".into()]);
    assert!(grpc.is_ok(), "{:?}", grpc.err());
}

#[test]
fn the_laser_reduction_keys_are_checked_and_named() {
    let load = |sets: &[&str]| Config::load(None, &sets.iter().map(|s| s.to_string()).collect::<Vec<_>>());
    let c = load(&["env.reduction=\"nmf\""]).unwrap();
    let spec = c.env.reduction_spec().unwrap();
    assert_eq!((spec.kind.as_str(), spec.beams, spec.bins), ("nmf", 60, 20));
    assert_eq!(load(&[]).unwrap().env.reduction_spec().unwrap().kind.as_str(), "minpool");
    for (sets, starts) in [
        (vec!["env.reduction=\"pca\""], "--set env.reduction=\"pca\": `env.reduction`"),
        (vec!["env.reduction=\"nmf\"", "env.laser_bins=0"], "--set env.laser_bins=0: `env.laser_bins` = 0"),
        (
            vec!["env.kind=\"pendulum\"", "env.reduction=\"nmf\""],
            "--set env.reduction=\"nmf\": `env.reduction`",
        ),
        (vec!["env.nmf.scans=0"], "--set env.nmf.scans=0: `env.nmf.scans` = 0"),
        (vec!["env.nmf.encode_iters=0"], "--set env.nmf.encode_iters=0: `env.nmf.encode_iters` = 0"),
        (vec!["env.nmf.encode_tol=-1.0"], "--set env.nmf.encode_tol=-1.0: `env.nmf.encode_tol` = -1"),
        (vec!["env.nmf.fit_iters=0"], "--set env.nmf.fit_iters=0: `env.nmf.fit_iters` = 0"),
    ] {
        let e = load(&sets).unwrap_err().to_string();
        assert!(e.starts_with(starts), "{sets:?}: {e}");
    }
    let e = load(&["env.reduction=\"nmf\"", "env.laser_bins=0"]).unwrap_err().to_string();
    assert!(e.contains("1..=256 with env.reduction = \"nmf\""), "{e}");
    let e = load(&["env.nmf.scanz=3"]).unwrap_err().to_string();
    assert!(e.contains("env.nmf.scans"), "{e}");
}
