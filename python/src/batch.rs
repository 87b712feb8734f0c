//! [`Batch`]: N environments stepped together for the Python vector env, EnvPool
//! style. The envs live in `roam_sim::VecEnv` shards (one per thread), so the
//! auto-reset is the Rust `VecEnv`'s own — same-step: an env whose episode ends is
//! reset inside the same `step`, its row of the returned observations is already the
//! next episode's first, and the observation the episode ended in is kept
//! ([`Batch::final_obs`]). Every step writes straight into caller-owned slices (the
//! fresh numpy arrays of the Python step), reduced by the spec's laser min-pooling,
//! so nothing is allocated here per step. Pure Rust, no Python.

use crate::envs::AnyEnv;
use crate::spec::Spec;
use rayon::prelude::*;
use roam_sim::{Outcome, VecEnv};

/// Where one step's results go (`obs` is `N × obs_dim`, the rest `N`).
pub struct StepOut<'a> {
    pub obs: &'a mut [f32],
    pub rewards: &'a mut [f64],
    pub terminated: &'a mut [bool],
    pub truncated: &'a mut [bool],
}

pub struct Batch {
    spec: Spec,
    shards: Vec<VecEnv<AnyEnv>>,
    /// Envs per shard (the last may hold fewer).
    chunk: usize,
    n: usize,
    threads: Option<rayon::ThreadPool>,
}

/// Checks that `actions` is `n × act_dim` finite numbers; the error names the entry.
pub fn check_actions(actions: &[f32], n: usize, act_dim: usize) -> Result<(), String> {
    if actions.len() != n * act_dim {
        return Err(format!(
            "actions: expected {n} × {act_dim} = {} numbers (shape ({n}, {act_dim})), got {}",
            n * act_dim,
            actions.len()
        ));
    }
    match actions.iter().position(|a| !a.is_finite()) {
        None => Ok(()),
        Some(i) => Err(format!(
            "actions[{}, {}] = {} is not a finite number (NaN or infinite actions are refused)",
            i / act_dim,
            i % act_dim,
            actions[i]
        )),
    }
}

impl Batch {
    /// `n ≥ 1` envs of `spec`, stepped on `threads` threads (1 = the caller's).
    pub fn new(spec: Spec, n: usize, threads: usize) -> Result<Batch, String> {
        if n == 0 {
            return Err("num_envs = 0; allowed: at least 1".into());
        }
        if !(1..=256).contains(&threads) {
            return Err(format!("num_threads = {threads}; allowed: 1 ..= 256"));
        }
        let chunk = n.div_ceil(threads);
        let mut envs = spec.build(n)?;
        let mut shards = Vec::new();
        while !envs.is_empty() {
            let rest = envs.split_off(chunk.min(envs.len()));
            shards.push(VecEnv::new(envs).map_err(|e| e.to_string())?);
            envs = rest;
        }
        let threads = if shards.len() > 1 {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(shards.len())
                .thread_name(|i| format!("roam-step-{i}"))
                .build()
                .map_err(|e| format!("starting {} stepping threads: {e}", shards.len()))?;
            Some(pool)
        } else {
            None
        };
        Ok(Batch { spec, shards, chunk, n, threads })
    }

    pub fn num_envs(&self) -> usize {
        self.n
    }

    pub fn spec(&self) -> &Spec {
        &self.spec
    }

    /// Resets every env (with `Some(seed)`, env `i` gets `seed + i`, as the Rust
    /// `VecEnv` and Gymnasium do) and writes the first observations into `obs`.
    pub fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) {
        let od = self.spec.obs_dim();
        for (s, (shard, out)) in self.shards.iter_mut().zip(obs.chunks_mut(self.chunk * od)).enumerate() {
            shard.reset(seed.map(|x| x.wrapping_add((s * self.chunk) as u64)));
            reduce_rows(&self.spec, shard.obs(), out);
        }
    }

    /// Resets env `i` with `seeds[i]` (`None`: its stream continues), Gymnasium's
    /// per-env seed list, and writes the first observations into `obs`. The error
    /// names a list of the wrong length.
    pub fn reset_each(&mut self, seeds: &[Option<u64>], obs: &mut [f32]) -> Result<(), String> {
        if seeds.len() != self.n {
            return Err(format!(
                "seed: a list of {} seeds for {} envs; give one int (env i gets seed + i), None, or a list \
                 of num_envs = {} ints or Nones",
                seeds.len(),
                self.n,
                self.n
            ));
        }
        let od = self.spec.obs_dim();
        let shards =
            self.shards.iter_mut().zip(seeds.chunks(self.chunk)).zip(obs.chunks_mut(self.chunk * od));
        for ((shard, s), out) in shards {
            shard.reset_each(s).map_err(|e| e.to_string())?;
            reduce_rows(&self.spec, shard.obs(), out);
        }
        Ok(())
    }

    /// Steps every env with its row of `actions` (`N × act_dim`, checked: shape
    /// and finiteness), auto-resetting finished episodes; returns how many ended.
    pub fn step(&mut self, actions: &[f32], out: StepOut<'_>) -> Result<usize, String> {
        let (od, ad, chunk) = (self.spec.obs_dim(), self.spec.act_dim(), self.chunk);
        check_actions(actions, self.n, ad)?;
        let spec = &self.spec;
        let work = self
            .shards
            .iter_mut()
            .zip(actions.chunks(chunk * ad))
            .zip(out.obs.chunks_mut(chunk * od))
            .zip(out.rewards.chunks_mut(chunk))
            .zip(out.terminated.chunks_mut(chunk))
            .zip(out.truncated.chunks_mut(chunk));
        let one = |(((((shard, a), o), r), te), tr): ShardJob<'_>| -> usize {
            // The length was checked above, so a shard's step cannot fail.
            let _ = shard.step(a);
            reduce_rows(spec, shard.obs(), o);
            r.iter_mut().zip(shard.rewards()).for_each(|(o, x)| *o = *x as f64);
            te.copy_from_slice(shard.terminated());
            tr.copy_from_slice(shard.truncated());
            te.iter().zip(tr.iter()).filter(|(a, b)| **a || **b).count()
        };
        Ok(match &self.threads {
            None => work.map(one).sum(),
            Some(pool) => pool.install(|| work.par_bridge().map(one).sum()),
        })
    }

    /// The (reduced) observation every env's last step ended in: for an env whose
    /// episode ended, its final observation; for the others, the current one.
    pub fn final_obs(&self, out: &mut [f32]) {
        let od = self.spec.obs_dim();
        for (shard, o) in self.shards.iter().zip(out.chunks_mut(self.chunk * od)) {
            reduce_rows(&self.spec, shard.next_obs(), o);
        }
    }

    /// `(return, length, outcome)` of env `i`'s episode if it ended in the last step.
    pub fn finished(&self, i: usize) -> Option<(f64, u32, Outcome)> {
        let shard = &self.shards[i / self.chunk];
        let j = i % self.chunk;
        shard.finished_episode(j).map(|(r, l)| (r, l, shard.outcomes()[j]))
    }

    /// Env `i` (for pictures).
    pub fn env(&self, i: usize) -> &AnyEnv {
        &self.shards[i / self.chunk].envs()[i % self.chunk]
    }
}

type ShardJob<'a> =
    (((((&'a mut VecEnv<AnyEnv>, &'a [f32]), &'a mut [f32]), &'a mut [f64]), &'a mut [bool]), &'a mut [bool]);

/// Reduces each raw observation row of `raw` into its row of `out`.
#[inline]
fn reduce_rows(spec: &Spec, raw: &[f32], out: &mut [f32]) {
    let (rd, od) = (spec.raw_obs_dim(), spec.obs_dim());
    for (r, o) in raw.chunks_exact(rd).zip(out.chunks_exact_mut(od)) {
        spec.reduce(r, o);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env_section::EnvKind;
    use roam_sim::Env;

    fn outputs(n: usize, od: usize) -> (Vec<f32>, Vec<f64>, Vec<bool>, Vec<bool>) {
        (vec![0.0; n * od], vec![0.0; n], vec![false; n], vec![false; n])
    }

    /// Sharded over threads or not, the batch gives the Rust `VecEnv`'s results bit
    /// for bit (same seeds, same auto-reset), reduced by the spec's pooling.
    #[test]
    fn threads_change_nothing_and_match_the_rust_vec_env() {
        // 50-step episodes, so timeouts and collisions both end episodes often.
        let spec =
            Spec::resolve(EnvKind::Nav, None, &[("max_steps".into(), toml::Value::Integer(50))]).unwrap();
        let (n, od) = (5, spec.obs_dim());
        let mut reference = VecEnv::new(spec.build(n).unwrap()).unwrap();
        reference.reset(Some(3));
        let mut batches: Vec<Batch> =
            [1, 2, 3].iter().map(|t| Batch::new(spec.clone(), n, *t).unwrap()).collect();
        let mut ends = 0;
        for b in &mut batches {
            b.reset(Some(3), &mut vec![0.0; n * od]);
        }
        for step in 0..400 {
            let actions: Vec<f32> =
                (0..n * 2).map(|i| ((i * 7 + step * 3) % 11) as f32 / 5.0 - 1.0).collect();
            reference.step(&actions).unwrap();
            let mut want = vec![0.0; n * od];
            reduce_rows(&spec, reference.obs(), &mut want);
            for b in &mut batches {
                let (mut o, mut r, mut te, mut tr) = outputs(n, od);
                let out = StepOut { obs: &mut o, rewards: &mut r, terminated: &mut te, truncated: &mut tr };
                ends += b.step(&actions, out).unwrap();
                let want_r: Vec<f64> = reference.rewards().iter().map(|x| *x as f64).collect();
                assert_eq!((&o, &r), (&want, &want_r), "step {step}");
                assert_eq!((te.as_slice(), tr.as_slice()), (reference.terminated(), reference.truncated()));
                let mut fin = vec![0.0; n * od];
                b.final_obs(&mut fin);
                let mut want_fin = vec![0.0; n * od];
                reduce_rows(&spec, reference.next_obs(), &mut want_fin);
                assert_eq!(fin, want_fin, "step {step}: final observations");
                for i in 0..n {
                    assert_eq!(b.finished(i).map(|f| (f.0, f.1)), reference.finished_episode(i));
                }
            }
        }
        assert!(ends >= 3 * n * 8, "episodes ended: {ends}");
        assert_eq!(batches[2].env(4).observation_space().dim(), spec.raw_obs_dim());
    }

    #[test]
    fn bad_actions_and_sizes_are_refused_with_what_was_wrong() {
        let spec = Spec::resolve(EnvKind::Pendulum, None, &[]).unwrap();
        let mut b = Batch::new(spec, 2, 1).unwrap();
        let (mut o, mut r, mut te, mut tr) = outputs(2, 3);
        let out = StepOut { obs: &mut o, rewards: &mut r, terminated: &mut te, truncated: &mut tr };
        let e = b.step(&[0.0, f32::NAN], out).unwrap_err();
        assert!(e.contains("actions[1, 0] = NaN"), "{e}");
        let e = check_actions(&[0.0; 3], 2, 1).unwrap_err();
        assert!(e.contains("shape (2, 1)") && e.contains("got 3"), "{e}");
        let spec = Spec::resolve(EnvKind::Pendulum, None, &[]).unwrap();
        assert!(Batch::new(spec.clone(), 0, 1).err().unwrap().contains("num_envs"));
        assert!(Batch::new(spec, 2, 0).err().unwrap().contains("num_threads"));
    }
}
