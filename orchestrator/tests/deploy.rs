//! The Kubernetes manifests agree with the binary they run (no cluster needed): every
//! container's `args` parse with the real command line, the ConfigMap's
//! `config.toml` loads with each role's overrides, the addresses the roles bind and
//! the ones their clients dial meet on the Services' ports, every actor id the
//! Indexed Job can give is one the learner accepts, kustomization.yaml lists every
//! manifest, and every role mounts the TLS Secret its configuration names. (The
//! manifests once passed flags the roles never had.) That the Jobs end with the run,
//! as processes, and that the rendered objects are valid Kubernetes:
//! `tests/tests/k8s_jobs.rs`.

use clap::Parser;
use roam_config::Config;
use roam_orchestrator::cli::{Cli, Command};
use std::path::{Path, PathBuf};

fn k8s() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/k8s")
}

fn read(name: &str) -> String {
    let p = k8s().join(name);
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// The items of every `args:` list of a manifest (one list per container), in order.
fn container_args(yaml: &str) -> Vec<Vec<String>> {
    let mut lists = Vec::new();
    let mut lines = yaml.lines().peekable();
    while let Some(line) = lines.next() {
        if line.trim() != "args:" {
            continue;
        }
        let indent = line.len() - line.trim_start().len();
        let mut args = Vec::new();
        while let Some(next) = lines.peek() {
            let t = next.trim_start();
            let ind = next.len() - t.len();
            if t.starts_with('#') {
                lines.next();
                continue;
            }
            if ind < indent || !t.starts_with("- ") {
                break;
            }
            args.push(t[2..].trim().trim_matches('"').to_owned());
            lines.next();
        }
        lists.push(args);
    }
    lists
}

/// `completions: N` of a manifest's first Job.
fn completions(yaml: &str) -> usize {
    yaml.lines()
        .find_map(|l| l.trim().strip_prefix("completions:"))
        .map(|n| n.trim().parse().unwrap())
        .expect("a completions: line")
}

/// The role's parsed command line, with `$(ROAM_ACTOR_ID)` set to `actor_id` and the
/// config path pointed at the repository's config.toml.
fn parse(args: &[String], actor_id: usize) -> Cli {
    let config = k8s().join("config.toml");
    let args: Vec<String> = args
        .iter()
        .map(|a| {
            a.replace("$(ROAM_ACTOR_ID)", &actor_id.to_string())
                .replace("/etc/roam/config/config.toml", config.to_str().unwrap())
        })
        .collect();
    Cli::try_parse_from(std::iter::once("orchestrator".to_owned()).chain(args.iter().cloned()))
        .unwrap_or_else(|e| panic!("the manifest's args {args:?} do not parse:\n{e}"))
}

fn loaded(config: &Option<PathBuf>, sets: &[String]) -> Config {
    let cfg = Config::load(config.as_deref(), sets)
        .unwrap_or_else(|e| panic!("config {config:?} with {sets:?} does not load: {e:#}"));
    cfg.validate().unwrap_or_else(|e| panic!("config {config:?} with {sets:?}: {e:#}"));
    cfg
}

fn port(addr: &str) -> u16 {
    addr.rsplit_once(':').and_then(|(_, p)| p.parse().ok()).unwrap_or_else(|| panic!("no port in {addr:?}"))
}

/// `port: N` of the Service port named `name` in a manifest.
fn service_port(yaml: &str, name: &str) -> u16 {
    let line = yaml
        .lines()
        .find(|l| l.contains(&format!("name: {name}, port:")))
        .unwrap_or_else(|| panic!("no Service port {name}"));
    let after = line.split("port:").nth(1).unwrap();
    after.trim().split(|c: char| !c.is_ascii_digit()).next().unwrap().parse().unwrap()
}

#[test]
fn the_manifests_run_the_binary_as_it_is() {
    let client = loaded(&Some(k8s().join("config.toml")), &[]);

    let learner_yaml = read("learner.yaml");
    let [learner_args] = container_args(&learner_yaml).try_into().expect("one learner container");
    let Command::Learner(l) = parse(&learner_args, 0).command else {
        panic!("{learner_args:?}: not learner")
    };
    assert!(l.auto_resume && !l.resume, "a restarted learner pod resumes, a fresh volume starts the run");
    let cfg = loaded(&l.role.config, &l.role.set);
    assert_eq!(port(&cfg.transport.learner_addr), port(&client.transport.learner_addr));
    assert_eq!(port(&client.transport.learner_addr), service_port(&learner_yaml, "grpc"));
    assert!(client.transport.learner_addr.starts_with("roam-learner:"), "clients dial the learner's Service");

    let inference_yaml = read("inference.yaml");
    let [inference_args] = container_args(&inference_yaml).try_into().expect("one inference container");
    let Command::Inference(i) = parse(&inference_args, 0).command else { panic!("not inference") };
    let cfg = loaded(&i.config, &i.set);
    assert_eq!(port(&cfg.transport.inference_addr), port(&client.transport.inference_addr));
    assert_eq!(port(&client.transport.inference_addr), service_port(&inference_yaml, "grpc"));
    assert!(client.transport.inference_addr.starts_with("roam-inference:"));

    let actors_yaml = read("actors.yaml");
    assert!(actors_yaml.contains("kind: Job") && actors_yaml.contains("completionMode: Indexed"));
    assert!(
        actors_yaml.contains("batch.kubernetes.io/job-completion-index"),
        "actor ids are completion indexes"
    );
    let [actor_args] = container_args(&actors_yaml).try_into().expect("one actor container");
    let n = completions(&actors_yaml);
    assert_eq!(n, client.up.actors, "roam-actor completions = [up] actors of config.toml");
    for id in 0..n {
        let Command::Actor(a) = parse(&actor_args, id).command else { panic!("not actor") };
        assert_eq!(a.id as usize, id);
        assert!(a.learner_may_restart, "actor pods outlive a learner pod restart");
        let cfg = loaded(&a.role.config, &a.role.set);
        assert!((a.id as usize) < cfg.up.actors);
        assert_eq!(cfg.transport.learner_addr, client.transport.learner_addr);
    }

    // Every role reads the token from the mounted Secret.
    for yaml in [&learner_yaml, &inference_yaml, &actors_yaml] {
        assert!(yaml.contains("name: ROAM_TOKEN_FILE"), "{yaml}");
    }
    assert_eq!(client.auth.token_file_env, "ROAM_TOKEN_FILE");

    let kustomization = read("kustomization.yaml");
    let files =
        ["namespace.yaml", "learner.yaml", "inference.yaml", "actors.yaml", "networkpolicy.yaml", "pdb.yaml"];
    for f in files.iter().chain(&["config.toml"]) {
        assert!(kustomization.contains(&format!("- {f}")), "kustomization.yaml lists {f}");
    }
}

/// Every gRPC link is mutual TLS: `config.toml`'s `[tls]` points at the mounted
/// `roam-tls` Secret, every role mounts it there, and with the roles' own overrides
/// the configuration passes the bind rule (TLS and a token beyond loopback).
#[test]
fn every_role_mounts_the_tls_secret_its_configuration_names() {
    let client = loaded(&Some(k8s().join("config.toml")), &[]);
    assert!(client.tls.enabled && client.tls.require_client_cert, "mutual TLS on: {:?}", client.tls);
    for f in [&client.tls.cert_file, &client.tls.key_file, &client.tls.ca_file] {
        assert!(f.starts_with("/etc/roam/tls/"), "{f} is in the mounted Secret");
    }
    for file in ["learner.yaml", "inference.yaml", "actors.yaml"] {
        let yaml = read(file);
        assert!(yaml.contains("mountPath: /etc/roam/tls"), "{file} mounts the TLS Secret");
        assert!(yaml.contains("secretName: roam-tls"), "{file} mounts roam-tls");
        assert!(
            yaml.contains("secretName: roam-token, defaultMode: 0440"),
            "{file}: the token is readable by owner and group only (roam refuses more)"
        );
    }
    assert!(!client.tls.allow_insecure_remote, "the manifests never allow plaintext beyond loopback");
}

/// Each role's configuration as its manifest's container runs it (actor 0's).
fn role_config(file: &str) -> Config {
    let [args] = container_args(&read(file)).try_into().expect("one container");
    match parse(&args, 0).command {
        Command::Learner(l) => loaded(&l.role.config, &l.role.set),
        Command::Inference(i) => loaded(&i.config, &i.set),
        Command::Actor(a) => loaded(&a.role.config, &a.role.set),
        _ => panic!("{file}: {args:?} is not a role"),
    }
}

/// kubelet's HTTP probes speak what the metrics port serves: plain HTTP, or
/// `scheme: HTTPS` where the role's `tls.metrics_tls` puts `/healthz` behind TLS (kubelet
/// does not verify the certificate of an HTTPS probe). Turning `metrics_tls` on
/// without the probes' scheme would make every pod unready and then restart it.
#[test]
fn the_probes_speak_what_each_metrics_port_serves() {
    for file in ["learner.yaml", "inference.yaml", "actors.yaml"] {
        let tls = role_config(file).tls.metrics_tls;
        let yaml = read(file);
        let probes: Vec<&str> = yaml.lines().filter(|l| l.contains("httpGet:")).collect();
        assert!(!probes.is_empty(), "{file} has HTTP probes");
        for p in probes {
            assert!(p.contains("path: /healthz") && p.contains("port: metrics"), "{file}: {p}");
            assert_eq!(
                p.contains("scheme: HTTPS"),
                tls,
                "{file}: probe {:?} with tls.metrics_tls = {tls}",
                p.trim()
            );
        }
    }
}
