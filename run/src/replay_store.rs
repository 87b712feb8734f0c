//! `checkpoints/replay/`: the replay saved incrementally with every checkpoint.
//!
//! Every transition the learner inserts has a run-wide index (0, 1, 2, … over the
//! whole run, resumes included). A save writes only what was inserted since the
//! previous one, as one *segment* (`seg-<from>-<to>.safetensors`: the rows with
//! indices `from..to`), and then a small *manifest* for the checkpoint's version
//! (`<version>.json`, [`ReplayManifest`]): the window of indices the replay held
//! (`start..end`) and the segments that cover it, oldest first. Both go through the
//! atomic writer, the segment first, so a manifest only ever names complete
//! segments. The ring buffer wraps, so older segments are superseded: once no kept
//! manifest names a segment it is deleted ([`RunDir::prune_replay`]), and so is a
//! manifest whose checkpoint was pruned.
//!
//! Resuming checkpoint `v` reads manifest `v` and pushes rows `start..end` back in
//! order ([`RunDir::load_replay`]): the same transitions, in the same order, as the
//! replay held when the checkpoint was written.

use std::collections::{BTreeMap, HashSet};
use std::path::PathBuf;

use roam_rl::checkpoint::{Checkpoint, CheckpointError, TensorRef};
use roam_rl::replay::{Replay, Transition};
use serde::{Deserialize, Serialize};

use crate::atomic::{atomic_write, is_temp_file};
use crate::error::{RunDirError, io_err};
use crate::layout::RunDir;

/// The folder in `checkpoints/`.
const REPLAY_DIR: &str = "replay";
/// The manifest format this roam writes and reads.
pub const REPLAY_MANIFEST_FORMAT: u32 = 1;
/// The six stored fields of a row, in file order (a segment written before n-step
/// returns has no `steps`: its rows span one step each).
const FIELDS: [&str; 6] = ["obs", "action", "reward", "next_obs", "terminated", "steps"];

/// One segment a manifest names: rows `from..to` in `file` (in `checkpoints/replay/`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SegmentRef {
    pub file: String,
    pub from: u64,
    pub to: u64,
}

impl SegmentRef {
    /// The segment of rows `from..to` (its file name follows from them).
    pub fn rows(from: u64, to: u64) -> SegmentRef {
        SegmentRef { file: format!("seg-{from}-{to}.safetensors"), from, to }
    }
}

/// What a checkpoint's replay was: rows `start..end` of the run, in `segments`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReplayManifest {
    pub format: u32,
    pub checkpoint_version: u64,
    pub obs_dim: usize,
    pub act_dim: usize,
    /// The oldest row the replay held, and one past the newest.
    pub start: u64,
    pub end: u64,
    /// Oldest first; together they cover `start..end`.
    pub segments: Vec<SegmentRef>,
}

impl ReplayManifest {
    /// Transitions the replay held.
    pub fn len(&self) -> u64 {
        self.end - self.start
    }

    pub fn is_empty(&self) -> bool {
        self.start == self.end
    }
}

/// Rows `from..from + n` of the run, copied out of the replay (the only work a
/// save does on the learner's thread), to be written by [`RunDir::write_segment`].
#[derive(Debug, Clone)]
pub struct Segment {
    pub from: u64,
    pub rows: usize,
    obs_dim: usize,
    act_dim: usize,
    /// One flat array per field of [`FIELDS`].
    data: [Vec<f32>; 6],
}

impl Segment {
    /// Copies rows `from..to` of the run out of `replay`, whose own first insert was
    /// row `base` of the run. The rows must still be in the replay.
    pub fn copy(replay: &Replay, base: u64, from: u64, to: u64) -> Segment {
        let (tensors, _) = replay.state();
        let widths: Vec<usize> = tensors.iter().map(|t| t.data.len() / replay.len().max(1)).collect();
        let rows = (to - from) as usize;
        let mut data: [Vec<f32>; 6] = std::array::from_fn(|k| Vec::with_capacity(rows * widths[k]));
        for g in from..to {
            // The replay started empty, so its k-th insert sits at k mod capacity.
            let at = ((g - base) % replay.capacity() as u64) as usize;
            for (k, t) in tensors.iter().enumerate() {
                data[k].extend_from_slice(&t.data[at * widths[k]..(at + 1) * widths[k]]);
            }
        }
        Segment { from, rows, obs_dim: widths[0], act_dim: widths[1], data }
    }

    pub fn to(&self) -> u64 {
        self.from + self.rows as u64
    }
}

impl RunDir {
    pub fn replay_dir(&self) -> PathBuf {
        self.checkpoints_dir().join(REPLAY_DIR)
    }

    fn manifest_path(&self, version: u64) -> PathBuf {
        self.replay_dir().join(format!("{version}.json"))
    }

    /// Writes `seg` (atomically) and returns how a manifest names it.
    pub fn write_segment(&self, seg: &Segment) -> Result<SegmentRef, RunDirError> {
        let dir = self.replay_dir();
        std::fs::create_dir_all(&dir).map_err(io_err(&dir))?;
        let named = SegmentRef::rows(seg.from, seg.to());
        let path = dir.join(&named.file);
        let (o, a, n) = (seg.obs_dim, seg.act_dim, seg.rows);
        let shapes = [vec![n, o], vec![n, a], vec![n], vec![n, o], vec![n], vec![n]];
        let tensors: Vec<TensorRef<'_>> = FIELDS
            .iter()
            .zip(shapes)
            .zip(&seg.data)
            .map(|((name, shape), data)| TensorRef { name: format!("replay.{name}"), shape, data })
            .collect();
        let meta = BTreeMap::from([("replay.from".to_string(), seg.from.to_string())]);
        let bytes = roam_rl::checkpoint::to_safetensors(&tensors, &meta)
            .map_err(|msg| CheckpointError::Format { path: path.clone(), msg })?;
        atomic_write(&path, &bytes).map_err(io_err(&path))?;
        Ok(named)
    }

    /// Writes the manifest of `m.checkpoint_version` (atomically; after its segments).
    pub fn write_manifest(&self, m: &ReplayManifest) -> Result<PathBuf, RunDirError> {
        let dir = self.replay_dir();
        std::fs::create_dir_all(&dir).map_err(io_err(&dir))?;
        let path = self.manifest_path(m.checkpoint_version);
        let text = serde_json::to_string_pretty(m)
            .map_err(|e| RunDirError::Csv { path: path.clone(), message: e.to_string() })?;
        atomic_write(&path, text.as_bytes()).map_err(io_err(&path))?;
        Ok(path)
    }

    /// The manifest of checkpoint `version`, if it was written; one of another
    /// format, or that does not parse, is an error naming the file.
    pub fn replay_manifest(&self, version: u64) -> Result<Option<ReplayManifest>, RunDirError> {
        let path = self.manifest_path(version);
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(io_err(&path)(e)),
        };
        let bad =
            |key: &str, message: String| RunDirError::Meta { path: path.clone(), key: key.into(), message };
        let format = serde_json::from_str::<serde_json::Value>(&text)
            .map_err(|e| bad("(file)", e.to_string()))?
            .get("format")
            .and_then(|v| v.as_u64());
        if format != Some(REPLAY_MANIFEST_FORMAT as u64) {
            return Err(RunDirError::Format {
                path,
                what: "replay manifest",
                found: format.map_or("none".into(), |f| f.to_string()),
                supported: REPLAY_MANIFEST_FORMAT,
                roam: env!("CARGO_PKG_VERSION"),
                migrates: "",
            });
        }
        let m: ReplayManifest = serde_json::from_str(&text).map_err(|e| bad("(file)", e.to_string()))?;
        check_covers(&m).map_err(|msg| bad("segments", msg))?;
        Ok(Some(m))
    }

    /// Pushes rows `m.start..m.end` from the manifest's segments into `replay`, in
    /// order; returns how many. A segment that is missing, of other dimensions or
    /// with a non-finite value is an error naming it.
    pub fn load_replay(&self, m: &ReplayManifest, replay: &mut Replay) -> Result<usize, RunDirError> {
        let (o, a) = (m.obs_dim, m.act_dim);
        // Only the segments holding rows of the window (`check_covers` checked those).
        for s in m.segments.iter().filter(|s| s.to > m.start) {
            let path = self.replay_dir().join(&s.file);
            let ck = Checkpoint::load(&path)?;
            let n = (s.to - s.from) as usize;
            let get = |name: &str, w: usize| ck.tensor(&format!("replay.{name}"), &[n, w]);
            let (obs, action, next_obs) = (get("obs", o)?, get("action", a)?, get("next_obs", o)?);
            let reward = ck.tensor("replay.reward", &[n])?;
            let terminated = ck.tensor("replay.terminated", &[n])?;
            let ones = vec![1.0; n];
            let steps = roam_rl::replay::optional_steps(&ck, n, &ones)?;
            for g in s.from.max(m.start)..s.to.min(m.end) {
                let i = (g - s.from) as usize;
                if !roam_rl::replay::is_step_count(steps[i]) {
                    let msg = format!("row {g}: replay.steps = {} is not a whole number >= 1", steps[i]);
                    return Err(CheckpointError::Format { path: path.clone(), msg }.into());
                }
                replay
                    .push(Transition {
                        obs: &obs[i * o..(i + 1) * o],
                        action: &action[i * a..(i + 1) * a],
                        reward: reward[i],
                        next_obs: &next_obs[i * o..(i + 1) * o],
                        terminated: terminated[i] != 0.0,
                        steps: steps[i] as u32,
                    })
                    .map_err(|e| CheckpointError::Format {
                        path: path.clone(),
                        msg: format!("row {g}: {e}"),
                    })?;
            }
        }
        Ok(m.len() as usize)
    }

    /// Deletes the manifests of checkpoints that no longer exist, then every
    /// segment no remaining manifest names and the temp files of interrupted
    /// writes; returns how many files. Call it only between two saves.
    pub fn prune_replay(&self) -> Result<usize, RunDirError> {
        let dir = self.replay_dir();
        let names: Vec<String> = match std::fs::read_dir(&dir) {
            Ok(rd) => rd.filter_map(|e| e.ok()?.file_name().into_string().ok()).collect(),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(0),
            Err(e) => return Err(io_err(&dir)(e)),
        };
        let mut removed = 0;
        let mut named = HashSet::new();
        for v in names.iter().filter_map(|n| n.strip_suffix(".json")?.parse::<u64>().ok()) {
            if !self.checkpoint_path(v).is_file() {
                removed += remove(&self.manifest_path(v))?;
            } else if let Ok(Some(m)) = self.replay_manifest(v) {
                named.extend(m.segments.into_iter().map(|s| s.file));
            }
        }
        // Only this learner writes here, one save at a time: a temp file is a crash's.
        for seg in names.iter().filter(|n| n.starts_with("seg-") || is_temp_file(n)) {
            if !named.contains(seg) {
                removed += remove(&dir.join(seg))?;
            }
        }
        Ok(removed)
    }
}

impl RunDir {
    /// The checkpoint to resume ([`RunDir::resume_checkpoint`]: the newest finite
    /// one up to `latest`), and when `with_replay` the newest such that also has its
    /// replay manifest (a crash between a checkpoint and its replay save leaves one
    /// without), so that networks, counters and replay agree; when none has one
    /// (an older run directory), the newest finite one. `None` before the first
    /// checkpoint or when none is finite.
    pub fn resume_point(&self, with_replay: bool) -> Result<Option<(u64, PathBuf)>, RunDirError> {
        let newest = self.resume_checkpoint()?;
        let Some((v, _)) = &newest else { return Ok(None) };
        if !with_replay || self.manifest_path(*v).is_file() {
            return Ok(newest);
        }
        match self.resume_checkpoint_where(|v| self.manifest_path(v).is_file())? {
            Some((older, path)) => {
                tracing::warn!(
                    latest = v,
                    resumed = older,
                    "checkpoint {v} has no replay manifest (its save was cut \
                    short): resuming checkpoint {older}, the newest with one"
                );
                Ok(Some((older, path)))
            }
            None => Ok(newest),
        }
    }
}

fn remove(path: &std::path::Path) -> Result<usize, RunDirError> {
    match std::fs::remove_file(path) {
        Ok(()) => Ok(1),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(0),
        Err(e) => Err(io_err(path)(e)),
    }
}

/// The segments must be in order, without gaps, and cover `start..end`.
/// A bare file name: no separator, not `.` or `..` (a manifest names files of its own folder).
fn is_plain_name(f: &str) -> bool {
    !f.is_empty() && f != "." && f != ".." && !f.contains(['/', '\\', '\0'])
}

fn check_covers(m: &ReplayManifest) -> Result<(), String> {
    if m.start > m.end {
        return Err(format!("start {} is after end {}", m.start, m.end));
    }
    if let Some(s) = m.segments.iter().find(|s| !is_plain_name(&s.file)) {
        return Err(format!("segment file {:?} is not a file name in checkpoints/replay/", s.file));
    }
    let mut at = m.start;
    for s in m.segments.iter().filter(|s| s.to > m.start) {
        if s.from > at || s.to <= s.from {
            return Err(format!("{} ({}..{}) leaves rows from {at} uncovered", s.file, s.from, s.to));
        }
        at = at.max(s.to);
    }
    if at < m.end {
        return Err(format!("rows {at}..{} are in no segment", m.end));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn push(r: &mut Replay, k: u64) {
        let v = k as f32;
        let t = Transition {
            obs: &[v, -v],
            action: &[v / 10.0],
            reward: v,
            next_obs: &[v + 1.0, 0.0],
            terminated: k.is_multiple_of(3),
            steps: 1 + (k % 4) as u32,
        };
        r.push(t).unwrap();
    }

    /// The rows of a replay in insertion order, as (reward, terminated, steps).
    fn rows(r: &Replay) -> Vec<(f32, f32, f32)> {
        let (t, _) = r.state();
        let n = r.len();
        let start = if r.inserted() as usize > n { r.inserted() as usize % r.capacity() } else { 0 };
        (0..n).map(|k| (start + k) % n).map(|i| (t[2].data[i], t[4].data[i], t[5].data[i])).collect()
    }

    /// Saves like the learner does: the new rows as a segment, then the manifest.
    fn save(run: &RunDir, r: &Replay, version: u64, saved_to: &mut u64, segs: &mut Vec<SegmentRef>) {
        let end = r.inserted();
        let start = end - r.len() as u64;
        let from = (*saved_to).max(start);
        segs.retain(|s| s.to > start);
        if from < end {
            segs.push(run.write_segment(&Segment::copy(r, 0, from, end)).unwrap());
        }
        *saved_to = end;
        let m = ReplayManifest {
            format: 1,
            checkpoint_version: version,
            obs_dim: 2,
            act_dim: 1,
            start,
            end,
            segments: segs.clone(),
        };
        run.write_manifest(&m).unwrap();
        std::fs::write(run.checkpoint_path(version), b"x").unwrap();
        run.prune_replay().unwrap();
    }

    #[test]
    fn incremental_saves_rebuild_the_exact_replay_across_the_ring_wrapping() {
        let tmp = roam_tests::tempdir("replay-store");
        let run = RunDir::create_or_open(&tmp.path().join("run")).unwrap();
        let mut r = Replay::new(5, 2, 1, 0).unwrap();
        let (mut saved_to, mut segs) = (0, Vec::new());
        for k in 0..3 {
            push(&mut r, k);
        }
        save(&run, &r, 1, &mut saved_to, &mut segs);
        for k in 3..9 {
            push(&mut r, k);
        }
        save(&run, &r, 2, &mut saved_to, &mut segs);
        // The second save wrote only the new rows still held (3 was overwritten before
        // it): 4..9; the first segment is superseded.
        let m = run.replay_manifest(2).unwrap().unwrap();
        assert_eq!((m.start, m.end), (4, 9));
        assert_eq!(m.segments, vec![SegmentRef::rows(4, 9)]);
        let mut back = Replay::new(5, 2, 1, 0).unwrap();
        assert_eq!(run.load_replay(&m, &mut back).unwrap(), 5);
        assert_eq!(rows(&back), rows(&r), "the same transitions in the same order");
        // Version 1 still resumes its own three rows while its checkpoint is kept…
        let m1 = run.replay_manifest(1).unwrap().unwrap();
        let mut one = Replay::new(5, 2, 1, 0).unwrap();
        assert_eq!(run.load_replay(&m1, &mut one).unwrap(), 3);
        assert_eq!(rows(&one), vec![(0.0, 1.0, 1.0), (1.0, 0.0, 2.0), (2.0, 0.0, 3.0)]);
        // …and once it is pruned, its manifest and segment go.
        std::fs::remove_file(run.checkpoint_path(1)).unwrap();
        assert_eq!(run.prune_replay().unwrap(), 2);
        assert!(run.replay_manifest(1).unwrap().is_none());
        assert!(!run.replay_dir().join("seg-0-3.safetensors").exists());
    }
}
