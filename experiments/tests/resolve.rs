//! `--checkpoint` of `eval` and `export` (`roam_experiments::policy::resolve`): a
//! checkpoint file, a run directory, or the run directory's `checkpoints/latest`
//! pointer itself, which names the file to use.

use roam_experiments::policy::resolve;
use roam_run::RunDir;

/// A run directory whose `latest` points at checkpoint 7 (an empty file: `resolve`
/// only picks the file, loading it is the caller's).
fn run_with_latest_7() -> (roam_tests::TempDir, RunDir) {
    let dir = roam_tests::tempdir("resolve");
    let run = RunDir::create_or_open(&dir.path().join("run")).unwrap();
    std::fs::create_dir_all(run.checkpoints_dir()).unwrap();
    std::fs::write(run.checkpoint_path(7), b"").unwrap();
    run.set_latest(7).unwrap();
    (dir, run)
}

#[test]
fn a_run_directory_and_its_latest_pointer_both_name_the_latest_checkpoint() {
    let (dir, run) = run_with_latest_7();
    let want = run.checkpoint_path(7);
    assert_eq!(resolve(&dir.path().join("run")).unwrap(), want);
    assert_eq!(resolve(&run.checkpoints_dir().join("latest")).unwrap(), want, "the pointer is followed");
    assert_eq!(resolve(&want).unwrap(), want, "a checkpoint file is itself");
}

#[test]
fn neither_a_file_nor_a_run_directory_is_an_error_naming_it() {
    let dir = roam_tests::tempdir("resolve-missing");
    let e = format!("{:#}", resolve(&dir.path().join("nothing")).unwrap_err());
    assert!(e.contains("neither a file nor a run directory") && e.contains("nothing"), "{e}");
}
