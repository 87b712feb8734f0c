//! The run directory end to end on a temp folder: layout and names, typed CSV rows
//! (append, resume, quoting, torn lines, read back), the summary, checkpoints with
//! their metadata schema (write, load, migrate format 0, refuse other formats),
//! `latest`, pruning, temp files, the replay snapshot and the config snapshot.

use roam_rl::agent::Agent;
use roam_rl::checkpoint::Checkpoint;
use roam_rl::td3::{Td3, Td3Config};
use roam_run::{
    CheckpointMeta, EpisodeRow, LearnerCounters, LearnerRow, OpenMode, ReplayMatch, RunDir, RunDirError,
    atomic_write, read_rows,
};
use roam_tests::scratch as tmp;
use std::io::Write;

fn episode(env_step: u64, actor: u32, outcome: &str) -> EpisodeRow {
    EpisodeRow {
        env_step,
        actor,
        episode: 1,
        episode_return: 1.5,
        length: 10,
        outcome: outcome.into(),
        success_rate_50: 1.0,
        policy_version: 2,
        wall_time_s: 0.25,
    }
}

fn td3(hidden: usize) -> Td3 {
    Td3::new(4, 2, Td3Config { batch_size: 8, hidden: vec![hidden, hidden], ..Td3Config::default() }, 1)
}

#[test]
fn summary_from_the_last_episode_row_and_latest() {
    let base = tmp("summary");
    let run = RunDir::create(&base, Some("s")).unwrap();
    assert_eq!(run.summary(), None, "no episodes.csv yet");
    std::fs::write(
        run.episodes_csv_path(),
        "env_step,actor,episode,return,length,outcome,success_rate_50,policy_version,wall_time_s\n\
         187,0,1,-116.1,187,collision,0.0000,0,0.001\n\
         300032,1,2951,95.2,88,success,0.9200,11838,310.2\n\
         300040,1,29",
    )
    .unwrap();
    std::fs::write(run.checkpoint_path(11838), b"").unwrap();
    run.set_latest(11838).unwrap();
    let s = run.summary().unwrap();
    assert_eq!(
        (s.env_steps, s.episodes, s.success_rate_50),
        (300_032, 2951, 0.92),
        "torn last line left out"
    );
    assert_eq!((run.episodes_of_actor(0), run.episodes_of_actor(1), run.episodes_of_actor(2)), (1, 1, 0));
    assert_eq!(s.checkpoint, Some(run.checkpoint_path(11838)));
    let text = s.to_string();
    assert!(
        text.starts_with("2951 episodes (the last ended at env step 300032), success 92 % over the last 50"),
        "{text}"
    );
}

#[test]
fn layout_names_logs_and_collisions() {
    let base = tmp("layout");
    let a = RunDir::create(&base, None).unwrap();
    let b = RunDir::create(&base, None).unwrap();
    assert_ne!(a.path(), b.path(), "two runs in one second get distinct folders");
    assert!(a.checkpoints_dir().is_dir() && a.plots_dir().is_dir() && a.logs_dir().is_dir());
    let named = RunDir::create(&base, Some("exp-1")).unwrap();
    assert_eq!(named.path(), base.join("exp-1"));
    assert!(matches!(RunDir::create(&base, Some("exp-1")), Err(RunDirError::Exists { .. })));
    for bad in ["", "../x", ".hidden", "a/b", "a b"] {
        assert!(matches!(RunDir::create(&base, Some(bad)), Err(RunDirError::BadName { .. })), "{bad:?}");
    }
    // Role logs: append across restarts, names checked.
    assert_eq!(named.log_path("actor-1").unwrap(), named.path().join("logs/actor-1.log"));
    writeln!(named.open_log("learner").unwrap(), "one").unwrap();
    writeln!(named.open_log("learner").unwrap(), "two").unwrap();
    assert_eq!(std::fs::read_to_string(named.log_path("learner").unwrap()).unwrap(), "one\ntwo\n");
    assert!(named.log_path("../x").is_err());
    // --run-dir: creates, then reopens the same run; refuses a foreign folder.
    let exact = base.join("exact");
    RunDir::create_or_open(&exact).unwrap();
    RunDir::create_or_open(&exact).unwrap();
    let foreign = base.join("foreign");
    std::fs::create_dir_all(&foreign).unwrap();
    std::fs::write(foreign.join("x"), "x").unwrap();
    assert!(matches!(RunDir::create_or_open(&foreign), Err(RunDirError::Exists { .. })));
    assert!(matches!(RunDir::open(&foreign), Err(RunDirError::NotARunDir { .. })));
}

#[test]
fn csv_append_resume_quote_torn_line_and_read_back() {
    let base = tmp("csv");
    let run = RunDir::create(&base, Some("r")).unwrap();
    run.episodes_writer(OpenMode::Append).unwrap().write(&episode(10, 0, "success")).unwrap();
    // A crash mid-row.
    let path = run.episodes_csv_path();
    let mut f = std::fs::OpenOptions::new().append(true).open(&path).unwrap();
    f.write_all(b"20,1,-3").unwrap();
    drop(f);
    {
        let mut w = run.episodes_writer(OpenMode::Append).unwrap();
        let mut e = episode(30, 1, "a,\"b\"");
        (e.episode_return, e.length, e.success_rate_50, e.policy_version, e.wall_time_s) =
            (-2.0, 20, 0.0, 3, 1.0);
        w.write(&e).unwrap();
    }
    let text = std::fs::read_to_string(&path).unwrap();
    assert_eq!(
        text,
        "env_step,actor,episode,return,length,outcome,success_rate_50,policy_version,wall_time_s\n\
         10,0,1,1.5,10,success,1.0000,2,0.250\n\
         30,1,1,-2,20,\"a,\"\"b\"\"\",0.0000,3,1.000\n"
    );
    let rows: Vec<EpisodeRow> = read_rows(&path).unwrap();
    assert_eq!(rows.len(), 2);
    assert_eq!((rows[1].outcome.as_str(), rows[1].episode_return), ("a,\"b\"", -2.0));
    // Replace starts the file over.
    run.episodes_writer(OpenMode::Replace).unwrap().write(&episode(5, 0, "timeout")).unwrap();
    assert_eq!(read_rows::<EpisodeRow>(&path).unwrap().len(), 1);
    // learner.csv: an empty actor loss stays empty and reads back as None.
    let row = LearnerRow {
        env_step: 100,
        updates: 50,
        critic_loss: 0.25,
        actor_loss: None,
        q_mean: -1.5,
        updates_per_s: 123.45,
        replay_size: 100,
        policy_version: 3,
    };
    let mut w = run.learner_writer(OpenMode::Append).unwrap();
    w.write(&row).unwrap();
    w.flush().unwrap();
    assert_eq!(
        std::fs::read_to_string(run.learner_csv_path()).unwrap(),
        "env_step,updates,critic_loss,actor_loss,q_mean,updates_per_s,replay_size,policy_version\n\
         100,50,0.25,,-1.5,123.5,100,3\n"
    );
    let back: Vec<LearnerRow> = read_rows(&run.learner_csv_path()).unwrap();
    assert_eq!(back[0].actor_loss, None);
    // A learner.csv of another layout is refused, naming both headers.
    std::fs::write(run.learner_csv_path(), "update,critic_loss\n1,2\n").unwrap();
    let e = run.learner_writer(OpenMode::Append).unwrap_err().to_string();
    assert!(
        e.contains("learner.csv") && e.contains("update,critic_loss") && e.contains("policy_version"),
        "{e}"
    );
    assert!(read_rows::<LearnerRow>(&run.learner_csv_path()).is_err());
}

#[test]
fn config_snapshot_has_a_format_and_other_formats_are_refused() {
    let base = tmp("config");
    let run = RunDir::create(&base, Some("r")).unwrap();
    assert_eq!(run.check_config_snapshot().unwrap(), None);
    run.write_config("[run]\nname = \"r\"\n").unwrap();
    let text = std::fs::read_to_string(run.config_path()).unwrap();
    assert!(
        text.starts_with("# roam run configuration, format 1 (roam ")
            && text.ends_with("[run]\nname = \"r\"\n")
    );
    assert_eq!(run.check_config_snapshot().unwrap(), Some(1));
    std::fs::write(run.config_path(), "[run]\nname = \"r\"\n").unwrap();
    assert_eq!(run.check_config_snapshot().unwrap(), Some(0), "no header: format 0, read as is");
    std::fs::write(run.config_path(), "# roam run configuration, format 7 (roam 9.0.0)\n").unwrap();
    let e = run.check_config_snapshot().unwrap_err().to_string();
    assert!(e.contains("config snapshot format version 7") && e.contains("reads version 1"), "{e}");
}

#[test]
fn latest_pointer_pruning_and_temp_files() {
    let base = tmp("ckpt");
    let run = RunDir::create(&base, Some("r")).unwrap();
    assert!(run.latest_checkpoint().unwrap().is_none());
    for v in [100, 200, 300] {
        atomic_write(&run.checkpoint_path(v), b"weights").unwrap();
        run.set_latest(v).unwrap();
    }
    assert_eq!(run.latest_checkpoint().unwrap(), Some((300, run.checkpoint_path(300))));
    assert_eq!(run.prune_checkpoints(2).unwrap(), 1);
    assert!(!run.checkpoint_path(100).exists() && run.checkpoint_path(200).exists());
    let names = || -> Vec<String> {
        std::fs::read_dir(run.checkpoints_dir())
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect()
    };
    assert_eq!(names().len(), 3, "no temp files left behind: {:?}", names());
    // A crash's temp file is removed at start, and never taken for a checkpoint.
    std::fs::write(run.checkpoints_dir().join(".400.safetensors.tmp-1-0"), b"half").unwrap();
    assert_eq!(run.latest_checkpoint().unwrap().unwrap().0, 300);
    assert_eq!(run.remove_temp_files().unwrap(), 1);
    assert_eq!(names().len(), 3);
    // A dangling or garbled pointer is a clear error.
    std::fs::remove_file(run.checkpoint_path(300)).unwrap();
    let e = run.latest_checkpoint().unwrap_err();
    assert!(e.to_string().contains("does not exist"), "{e}");
    atomic_write(&run.checkpoints_dir().join("latest"), b"junk").unwrap();
    assert!(run.latest_checkpoint().unwrap_err().to_string().contains("junk"));
}

#[test]
fn checkpoint_metadata_roundtrip_migration_and_refusals() {
    let base = tmp("meta");
    let run = RunDir::create(&base, Some("r")).unwrap();
    let agent = td3(8);
    let mut meta = CheckpointMeta::for_agent(&agent);
    meta.observation.laser_bins = Some(20);
    meta.env.scene = Some(1);
    let counters =
        LearnerCounters { version: 7, env_steps: 70, episodes: 3, rate_inserts: 70, rate_samples: 9 };
    meta.learner = Some(counters);
    let path = run.write_checkpoint(7, &agent, &meta).unwrap();
    assert_eq!(run.latest_checkpoint().unwrap(), Some((7, path.clone())));
    let mut back = td3(8);
    let loaded = run.load_checkpoint(&path, &mut back).unwrap();
    assert_eq!(loaded, meta);
    assert_eq!((loaded.format_version, loaded.algorithm.as_str()), (1, "td3"));
    assert_eq!(loaded.network.layers, vec![4, 8, 8, 2]);
    assert_eq!(back.policy().params(), agent.policy().params());
    // Another network shape is refused, naming both.
    let e = run.load_checkpoint(&path, &mut td3(16)).unwrap_err().to_string();
    assert!(e.contains("[4, 8, 8, 2]") && e.contains("[4, 16, 16, 2]"), "{e}");

    // Format 0: the counters as learner.* keys, migrated.
    let (t, mut keys) = agent.state();
    keys.insert("algo".into(), "td3".into());
    for (k, v) in
        [("version", 5), ("env_steps", 50), ("episodes", 2), ("rate_inserts", 50), ("rate_samples", 4)]
    {
        keys.insert(format!("learner.{k}"), v.to_string());
    }
    let v0 = run.checkpoint_path(5);
    std::fs::write(&v0, roam_rl::checkpoint::to_safetensors(&t, &keys).unwrap()).unwrap();
    let m0 = run.load_checkpoint(&v0, &mut td3(8)).unwrap();
    assert_eq!(
        m0.learner,
        Some(LearnerCounters { version: 5, env_steps: 50, episodes: 2, rate_inserts: 50, rate_samples: 4 })
    );

    // A newer format, and a file with neither schema nor counters, are refused.
    let mut future = keys.clone();
    future.insert(CheckpointMeta::KEY.into(), r#"{"format_version": 9, "new_field": 1}"#.into());
    let v9 = run.checkpoint_path(9);
    std::fs::write(&v9, roam_rl::checkpoint::to_safetensors(&t, &future).unwrap()).unwrap();
    let e = run.load_checkpoint(&v9, &mut td3(8)).unwrap_err().to_string();
    assert!(e.contains("checkpoint format version 9") && e.contains("reads version 1"), "{e}");
    keys.retain(|k, _| !k.starts_with("learner."));
    std::fs::write(&v9, roam_rl::checkpoint::to_safetensors(&t, &keys).unwrap()).unwrap();
    let e = run.load_checkpoint(&v9, &mut td3(8)).unwrap_err().to_string();
    assert!(e.contains("format version unknown"), "{e}");
}

#[test]
fn replay_snapshot_belongs_to_a_checkpoint() {
    let base = tmp("replay");
    let run = RunDir::create(&base, Some("r")).unwrap();
    assert!(matches!(run.replay_for(3).unwrap(), ReplayMatch::Missing { .. }));
    let mut replay = roam_rl::replay::Replay::new(16, 2, 1, 0).unwrap();
    for i in 0..5 {
        let x = [i as f32, 0.0];
        replay
            .push(roam_rl::replay::Transition {
                obs: &x,
                action: &[0.5],
                reward: 1.0,
                next_obs: &x,
                terminated: false,
                steps: 1,
            })
            .unwrap();
    }
    let bytes = roam_run::replay_snapshot_bytes(&replay, 3, &run.replay_path()).unwrap();
    run.write_replay(&bytes).unwrap();
    match run.replay_for(3).unwrap() {
        ReplayMatch::Usable { snapshot, saved } => {
            assert_eq!(saved, 3);
            let mut back = roam_rl::replay::Replay::new(16, 2, 1, 0).unwrap();
            assert_eq!(back.restore(&snapshot).unwrap(), 5);
        }
        other => panic!("{other:?}"),
    }
    assert!(matches!(run.replay_for(4).unwrap(), ReplayMatch::Usable { saved: 3, .. }));
    assert!(matches!(run.replay_for(2).unwrap(), ReplayMatch::Newer { saved: 3, .. }));
    // Format 0 snapshots (learner.version) still load.
    let ck = Checkpoint::load(&run.replay_path()).unwrap();
    let mut keys: std::collections::BTreeMap<String, String> = ck.meta.clone().into_iter().collect();
    keys.remove(roam_run::ReplayMeta::KEY);
    keys.insert("learner.version".into(), "2".into());
    let (t, _) = replay.state();
    run.write_replay(&roam_rl::checkpoint::to_safetensors(&t, &keys).unwrap()).unwrap();
    assert!(matches!(run.replay_for(2).unwrap(), ReplayMatch::Usable { saved: 2, .. }));
}
