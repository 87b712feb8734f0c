//! The NMF basis in a run directory: it round-trips through `nmf_basis.safetensors`
//! and through every checkpoint bit for bit (and encodes the same), a resumed run
//! uses the saved basis, and a missing, mis-shaped or corrupt basis is an error that
//! names the file and the problem.

use roam_rl::checkpoint::{Checkpoint, TensorRef};
use roam_rl::nmf::{BASIS_TENSOR, NmfBasis, NmfConfig};
use roam_rl::reducer::{Reducer, ReductionKind, ReductionSpec};
use roam_rl::reduction::StateReducer;
use roam_rl::td3::{Td3, Td3Config};
use roam_run::{CheckpointMeta, RunDir, RunDirError};
use roam_sim::Env;
use roam_sim::nav::{NavConfig, NavEnv};
use roam_tests::scratch as tmp;
use std::collections::BTreeMap;
use std::sync::Arc;

fn spec(bins: usize) -> ReductionSpec {
    let nmf = NmfConfig { scans: 200, fit_iters: 40, ..NmfConfig::default() };
    ReductionSpec { kind: ReductionKind::Nmf, beams: 20, bins, nmf }
}

fn env() -> NavEnv {
    NavEnv::new(NavConfig { beams: 20, scene: 1, ..NavConfig::default() }).unwrap()
}

fn encodings(r: &Reducer, env: &mut NavEnv) -> Vec<f32> {
    let mut obs = vec![0.0; env.observation_space().dim()];
    let mut out = vec![0.0; r.out_dim()];
    let mut all = Vec::new();
    for seed in 0..5 {
        env.reset(Some(100 + seed), &mut obs);
        r.reduce(&obs, &mut out);
        all.extend_from_slice(&out);
    }
    all
}

#[test]
fn the_basis_round_trips_through_the_run_directory_and_every_checkpoint() {
    let base = tmp("nmf-roundtrip");
    let mut run = RunDir::create(&base, Some("r")).unwrap();
    let mut e = env();
    let raw = e.observation_space().dim();
    let fitted = spec(6).fit_basis(&mut e).unwrap();
    assert_eq!(spec(6).fit_basis(&mut env()).unwrap(), fitted, "the fit is deterministic");
    let used = run.settle_nmf_basis(fitted.clone()).unwrap();
    assert_eq!(*used, fitted);
    assert!(run.nmf_basis_path().is_file());

    let agent =
        Td3::new(raw - 20 + 6, 2, Td3Config { batch_size: 8, hidden: vec![8, 8], ..Td3Config::default() }, 1);
    let path = run.write_checkpoint(3, &agent, &CheckpointMeta::for_agent(&agent)).unwrap();
    let from_ck = NmfBasis::from_checkpoint(&Checkpoint::load(&path).unwrap()).unwrap().unwrap();
    let from_file = run.read_nmf_basis().unwrap().unwrap();
    for b in [&from_ck, &from_file] {
        let bits = |b: &NmfBasis| b.w().iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(b), bits(&fitted), "bit-identical W");
        assert_eq!(b.gram(), fitted.gram());
    }
    let a = Reducer::with_basis(&spec(6), raw, used).unwrap();
    let b = Reducer::with_basis(&spec(6), raw, Arc::new(from_ck)).unwrap();
    assert_eq!(encodings(&a, &mut env()), encodings(&b, &mut env()), "the same encodings");

    // Resuming: the saved basis wins over a new fit (here: another seed's).
    let mut other = spec(6);
    other.nmf.seed = 9;
    let refit = other.fit_basis(&mut env()).unwrap();
    assert_ne!(refit, fitted);
    let mut again = RunDir::open(run.path()).unwrap();
    assert_eq!(*again.settle_nmf_basis(refit).unwrap(), fitted);
    assert_eq!(again.attached_nmf_basis().map(|b| (**b).clone()), Some(fitted));
}

fn message(e: RunDirError) -> String {
    e.to_string()
}

#[test]
fn a_missing_mismatched_or_corrupt_basis_is_an_error_naming_the_file() {
    let base = tmp("nmf-errors");
    let mut run = RunDir::create(&base, Some("r")).unwrap();
    let basis = spec(6).fit_basis(&mut env()).unwrap();
    let file = run.nmf_basis_path().display().to_string();
    // A run with checkpoints but no basis (trained with min-pooling).
    let agent = Td3::new(10, 2, Td3Config { batch_size: 8, hidden: vec![8, 8], ..Td3Config::default() }, 1);
    run.write_checkpoint(1, &agent, &CheckpointMeta::for_agent(&agent)).unwrap();
    let e = message(run.settle_nmf_basis(basis.clone()).unwrap_err());
    assert!(e.starts_with(&file) && e.contains("missing"), "{e}");

    // The configuration asks for 5 features, the file has 6.
    run.write_nmf_basis(&basis).unwrap();
    let five = spec(5).fit_basis(&mut env()).unwrap();
    let e = message(run.settle_nmf_basis(five).unwrap_err());
    assert!(e.starts_with(&file) && e.contains("20 beams × 6 features") && e.contains("20 × 5"), "{e}");

    // A negative, a non-finite entry; a wrong tensor shape; not a safetensors file.
    let path = run.nmf_basis_path();
    let write = |data: &[f32], shape: Vec<usize>| {
        let t = TensorRef { name: BASIS_TENSOR.into(), shape, data };
        std::fs::write(&path, roam_rl::checkpoint::to_safetensors(&[t], &BTreeMap::new()).unwrap()).unwrap();
    };
    let mut w = basis.w().to_vec();
    w[13] = -1.0;
    write(&w, vec![20, 6]);
    let e = message(run.settle_nmf_basis(basis.clone()).unwrap_err());
    assert!(e.starts_with(&file) && e.contains("W[2][1] = -1") && e.contains(">= 0"), "{e}");
    w[13] = f32::INFINITY;
    write(&w, vec![20, 6]);
    let e = message(run.settle_nmf_basis(basis.clone()).unwrap_err());
    assert!(e.starts_with(&file) && e.contains("inf") && e.contains("finite"), "{e}");
    write(&w, vec![120]);
    let e = message(run.settle_nmf_basis(basis.clone()).unwrap_err());
    assert!(e.starts_with(&file) && e.contains("[120]") && e.contains("[beams, rank]"), "{e}");
    std::fs::write(run.nmf_basis_path(), b"not safetensors").unwrap();
    let e = message(run.settle_nmf_basis(basis).unwrap_err());
    assert!(e.starts_with(&file) && e.contains("safetensors"), "{e}");
}
