//! roam's Kubernetes manifests as a cluster would run them, without a cluster.
//!
//! - The rendered kustomization (`deploy/k8s`) is made of valid objects of the Kubernetes API, checked by `kubernetes-validate` in strict
//!   mode (an unknown field is an error). There is no kustomize binary in CI, so
//!   `tests/python/k8s_render.py` applies the kustomizations' resources, namespace,
//!   images, generated ConfigMap and patches itself (it refuses any other field).
//! - Job semantics: each Job's container runs as a process with exactly the
//!   manifest's args and env, with only what a pod would supply replaced: the
//!   mounted volumes by temporary directories (the ConfigMap's rendered data, the
//!   token Secret, the TLS Secret with a throwaway CA and a certificate for
//!   localhost, the learner's volume), `0.0.0.0:<port>` binds by loopback port 0,
//!   the Services' names by the bound loopback addresses (appended `--set`s) and
//!   `$(VAR)` by the container's env (the Indexed Job's completion index), plus a
//!   small budget (appended `--set`s). The learner exits 0 at its budget, every
//!   actor index and the inference server exit 0 by themselves once it finished,
//!   and the learner run again on the same volume exits 0 and writes nothing.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

use roam_tests::{Reaper, logged_addr, orchestrator_command, python_command, tempdir, workspace_root};
use serde_json::Value;

/// The Kubernetes version the manifests are validated against (Indexed Jobs'
/// completion index annotation, `podReplacementPolicy`: 1.34 has both as GA).
const KUBERNETES: &str = "1.34";
const LIMIT: Duration = Duration::from_secs(120);
const TOKEN: &str = "k8s-jobs-test-token";

/// Renders `deploy/<dir>` with the test renderer (validating when `validate`), the
/// rendered objects.
fn render(dir: &str, validate: bool) -> Vec<Value> {
    let out_dir = tempdir("k8s-render");
    let json = out_dir.path().join("rendered.json");
    let mut cmd = python_command();
    cmd.arg(workspace_root().join("tests/python/k8s_render.py"))
        .arg(workspace_root().join("deploy").join(dir));
    cmd.arg("--json").arg(&json);
    if validate {
        cmd.args(["--validate", KUBERNETES]);
    }
    let o = cmd.output().expect("the tests' Python starts");
    let text = format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(
        o.status.success(),
        "deploy/{dir} does not render or is not valid Kubernetes {KUBERNETES}:\n{text}"
    );
    serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap()
}

#[test]
fn the_rendered_manifests_are_valid_kubernetes_objects() {
    for dir in ["k8s"] {
        let objs = render(dir, true);
        let kinds: Vec<&str> = objs.iter().filter_map(|o| o["kind"].as_str()).collect();
        for want in ["Namespace", "Job", "Service", "NetworkPolicy", "PodDisruptionBudget", "ConfigMap"] {
            assert!(kinds.contains(&want), "deploy/{dir} renders no {want}: {kinds:?}");
        }
        assert_eq!(kinds.iter().filter(|k| **k == "Job").count(), 3, "learner, inference, actors: {kinds:?}");
        assert!(
            !kinds.contains(&"Deployment") && !kinds.contains(&"StatefulSet"),
            "a run is finite: {kinds:?}"
        );
    }
}

/// The objects of `kind` named `name`.
fn object<'a>(objs: &'a [Value], kind: &str, name: &str) -> &'a Value {
    objs.iter()
        .find(|o| o["kind"] == kind && o["metadata"]["name"] == name)
        .unwrap_or_else(|| panic!("no {kind}/{name} rendered"))
}

/// Pod Security "restricted", as the namespace enforces it, on every pod of `job`.
fn assert_restricted(job: &Value) {
    let name = &job["metadata"]["name"];
    let pod = &job["spec"]["template"]["spec"];
    assert_eq!(pod["automountServiceAccountToken"], false, "{name}: no service-account token");
    assert_eq!(pod["securityContext"]["runAsNonRoot"], true, "{name}");
    assert_eq!(pod["securityContext"]["seccompProfile"]["type"], "RuntimeDefault", "{name}");
    assert_eq!(pod["restartPolicy"], "OnFailure", "{name}: a pod that exits 0 is done");
    for c in pod["containers"].as_array().unwrap() {
        let sc = &c["securityContext"];
        assert_eq!(sc["allowPrivilegeEscalation"], false, "{name}");
        assert_eq!(sc["capabilities"]["drop"], serde_json::json!(["ALL"]), "{name}");
        assert_eq!(sc["readOnlyRootFilesystem"], true, "{name}");
        assert!(c["resources"]["requests"]["cpu"].is_string(), "{name}: resource requests");
        assert!(c["resources"]["requests"]["memory"].is_string(), "{name}: resource requests");
    }
}

#[test]
fn every_pod_is_restricted_and_only_roam_reaches_the_data_ports() {
    let objs = render("k8s", false);
    let ns = object(&objs, "Namespace", "roam");
    assert_eq!(ns["metadata"]["labels"]["pod-security.kubernetes.io/enforce"], "restricted");
    for job in ["roam-learner", "roam-inference", "roam-actor"] {
        assert_restricted(object(&objs, "Job", job));
    }
    let np = &object(&objs, "NetworkPolicy", "roam-data-ports")["spec"];
    let data_rule = np["ingress"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["ports"].as_array().unwrap().iter().any(|p| p["port"] == 50051))
        .expect("a rule for the learner's port");
    assert_eq!(
        data_rule["from"],
        serde_json::json!([{ "podSelector": { "matchLabels": { "app.kubernetes.io/part-of": "roam" } } }])
    );
    let learner = &object(&objs, "Job", "roam-learner")["spec"]["template"]["spec"]["containers"][0];
    assert!(
        learner["startupProbe"]["failureThreshold"].as_u64().unwrap() >= 60,
        "minutes to restore a replay"
    );
    assert!(learner["image"].as_str().unwrap().starts_with("roam:"), "the kustomization's images: entry");
}

/// A temporary stand-in for what a pod has: its mounted volumes (mountPath → dir).
struct Pod {
    mounts: Vec<(String, PathBuf)>,
}

impl Pod {
    /// `path` with a mount's path replaced by its directory here.
    fn path(&self, path: &str) -> String {
        for (mount, dir) in &self.mounts {
            if let Some(rest) = path.strip_prefix(mount.as_str()) {
                return format!("{}{rest}", dir.display());
            }
        }
        path.to_owned()
    }
}

/// What each volume of the learner, inference and actor pods holds: the generated
/// ConfigMap's files, the token and TLS Secrets, the runs volume (kept across the two runs).
fn volumes(objs: &[Value], root: &Path) -> BTreeMap<String, PathBuf> {
    let cm = objs.iter().find(|o| o["kind"] == "ConfigMap").expect("the generated ConfigMap");
    let config = root.join("config");
    std::fs::create_dir_all(&config).unwrap();
    for (file, text) in cm["data"].as_object().unwrap() {
        std::fs::write(config.join(file), text.as_str().unwrap()).unwrap();
    }
    let token = root.join("token");
    std::fs::create_dir_all(&token).unwrap();
    std::fs::write(token.join("token"), TOKEN).unwrap();
    let owner_only = <std::fs::Permissions as std::os::unix::fs::PermissionsExt>::from_mode(0o600);
    std::fs::set_permissions(token.join("token"), owner_only).unwrap();
    let tls = root.join("tls");
    std::fs::create_dir_all(&tls).unwrap();
    let c = roam_proto::transport::tls_generate::run_certificates("k8s-jobs", &[]).unwrap();
    for (file, pem) in [("ca.pem", &c.ca_pem), ("cert.pem", &c.server_pem), ("key.pem", &c.server_key_pem)] {
        std::fs::write(tls.join(file), pem).unwrap();
    }
    // The configuration names the Secret's mount path: here, its stand-in.
    let toml = config.join("config.toml");
    let text = std::fs::read_to_string(&toml).unwrap();
    std::fs::write(&toml, text.replace("/etc/roam/tls", &tls.display().to_string())).unwrap();
    let runs = root.join("runs");
    std::fs::create_dir_all(&runs).unwrap();
    let name = cm["metadata"]["name"].as_str().unwrap().to_owned();
    BTreeMap::from([
        (name, config),
        ("roam-token".into(), token),
        ("roam-tls".into(), tls),
        ("roam-runs".into(), runs),
    ])
}

/// One container of a Job, runnable as a process.
struct Container {
    args: Vec<String>,
    env: Vec<(String, String)>,
    pod: Pod,
}

fn container(job: &Value, vols: &BTreeMap<String, PathBuf>) -> Container {
    let spec = &job["spec"]["template"]["spec"];
    let c = &spec["containers"][0];
    let source = |name: &str| -> String {
        let v = spec["volumes"].as_array().unwrap().iter().find(|v| v["name"] == name).unwrap();
        let key = ["configMap", "secret", "persistentVolumeClaim"]
            .iter()
            .find_map(|k| {
                v[k]["name"].as_str().or(v[k]["secretName"].as_str()).or(v[k]["claimName"].as_str())
            })
            .unwrap();
        key.to_owned()
    };
    let mounts = c["volumeMounts"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| {
            let src = source(m["name"].as_str().unwrap());
            let dir = vols.get(&src).unwrap_or_else(|| panic!("volume {src} has no stand-in")).clone();
            (m["mountPath"].as_str().unwrap().to_owned(), dir)
        })
        .collect();
    let args = c["args"].as_array().unwrap().iter().map(|a| a.as_str().unwrap().to_owned()).collect();
    let env = c["env"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| (e["name"].as_str().unwrap().to_owned(), e["value"].as_str().unwrap_or("").to_owned()))
        .collect();
    Container { args, env, pod: Pod { mounts } }
}

/// Small enough to finish in seconds on two busy cores.
const BUDGET: [&str; 6] = [
    "env.scene=1",
    "network.hidden=[32,32]",
    "replay.min_size=200",
    "run.random_steps=200",
    "learner.publish_every=10",
    "run.steps=1000",
];

impl Container {
    /// Starts the container's command with `index` as the completion index and
    /// `extra` appended (the Services' loopback addresses); stderr to `log`.
    fn spawn(&self, index: usize, extra: &[String], log: &Path) -> Child {
        let mut env: BTreeMap<String, String> =
            self.env.iter().map(|(k, v)| (k.clone(), self.pod.path(v))).collect();
        env.insert("ROAM_ACTOR_ID".into(), index.to_string());
        let args: Vec<String> = self
            .args
            .iter()
            .map(|a| {
                let mut a = match a.split_once('=') {
                    Some((k, v)) => format!("{k}={}", self.pod.path(v)),
                    None => self.pod.path(a),
                };
                for (k, v) in &env {
                    a = a.replace(&format!("$({k})"), v);
                }
                bind_loopback(&a)
            })
            .collect();
        let mut cmd = orchestrator_command();
        cmd.args(&args);
        for s in BUDGET.iter().map(|s| s.to_string()).chain(extra.iter().cloned()) {
            cmd.args(["--set", &s]);
        }
        cmd.env_remove("ROAM_TOKEN").envs(&env);
        cmd.stdout(Stdio::null()).stderr(std::fs::File::create(log).unwrap()).spawn().unwrap()
    }
}

/// A pod binds every interface; here every bind is an ephemeral loopback port.
fn bind_loopback(arg: &str) -> String {
    match arg.find("0.0.0.0:") {
        Some(i) => format!("{}127.0.0.1:0", &arg[..i]),
        None => arg.to_owned(),
    }
}

fn wait_exit(child: &mut Child, what: &str, log: &Path) -> std::process::ExitStatus {
    let t = Instant::now();
    loop {
        if let Some(s) = child.try_wait().unwrap() {
            return s;
        }
        if t.elapsed() > LIMIT {
            let _ = child.kill();
            panic!(
                "{what} did not exit within {LIMIT:?}:\n{}",
                std::fs::read_to_string(log).unwrap_or_default()
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Every file under `dir` with its bytes.
fn snapshot(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    let mut todo = vec![dir.to_path_buf()];
    while let Some(d) = todo.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                todo.push(p);
            } else if p.file_name() != Some("lock".as_ref()) {
                out.insert(p.clone(), std::fs::read(&p).unwrap());
            }
        }
    }
    out
}

fn assert_ok(status: std::process::ExitStatus, what: &str, log: &Path) {
    let text = std::fs::read_to_string(log).unwrap_or_default();
    assert!(status.success(), "{what} exited {status}, not 0:\n{text}");
}

#[test]
fn the_jobs_end_with_the_run_and_a_finished_run_stays_finished() {
    let objs = render("k8s", false);
    let root = tempdir("k8s-jobs");
    let vols = volumes(&objs, root.path());
    let job = |name: &str| container(object(&objs, "Job", name), &vols);
    let (learner, inference, actor) = (job("roam-learner"), job("roam-inference"), job("roam-actor"));
    let completions = object(&objs, "Job", "roam-actor")["spec"]["completions"].as_u64().unwrap() as usize;
    let logs = root.path().join("logs");
    std::fs::create_dir_all(&logs).unwrap();
    let log = |n: &str| logs.join(format!("{n}.log"));

    let mut l = learner.spawn(0, &[], &log("learner"));
    let mut reaper = Reaper(vec![l.id()]);
    let learner_at = logged_addr(&mut l, &log("learner"), "learner gRPC on ", LIMIT).unwrap();
    let dial_learner = format!("transport.learner_addr={learner_at}");
    let mut i = inference.spawn(0, std::slice::from_ref(&dial_learner), &log("inference"));
    reaper.0.push(i.id());
    let inference_at = logged_addr(&mut i, &log("inference"), "inference gRPC on ", LIMIT).unwrap();
    let dial = [dial_learner, format!("transport.inference_addr={inference_at}")];
    let mut actors: Vec<Child> =
        (0..completions).map(|k| actor.spawn(k, &dial, &log(&format!("actor-{k}")))).collect();
    reaper.0.extend(actors.iter().map(Child::id));

    assert_ok(
        wait_exit(&mut l, "the learner", &log("learner")),
        "the learner at its budget",
        &log("learner"),
    );
    for (k, a) in actors.iter_mut().enumerate() {
        let lg = log(&format!("actor-{k}"));
        assert_ok(wait_exit(a, "an actor", &lg), &format!("actor index {k} once the learner finished"), &lg);
    }
    assert_ok(
        wait_exit(&mut i, "inference", &log("inference")),
        "inference once the learner finished",
        &log("inference"),
    );
    let text = std::fs::read_to_string(log("inference")).unwrap();
    assert!(text.contains("the learner finished the run"), "inference stopped by itself:\n{text}");

    let runs = vols["roam-runs"].clone();
    let before = snapshot(&runs);
    assert!(before.keys().any(|p| p.extension() == Some("safetensors".as_ref())), "a checkpoint: {before:?}");
    let mut again = learner.spawn(0, &[], &log("learner-again"));
    reaper.0.push(again.id());
    let st = wait_exit(&mut again, "the learner run again", &log("learner-again"));
    assert_ok(st, "the learner run again on the finished run's volume", &log("learner-again"));
    let after = snapshot(&runs);
    assert_eq!(
        before.keys().collect::<Vec<_>>(),
        after.keys().collect::<Vec<_>>(),
        "a finished run rerun writes no file:\n{}",
        std::fs::read_to_string(log("learner-again")).unwrap()
    );
    assert!(before == after, "a finished run rerun changes no file");
}
