//! The deployment files agree with the binaries and with each other: every flag the
//! Kubernetes manifests and the compose file pass exists in the binary's `--help`, and the
//! images, binary paths, ports, probe endpoints, user, token paths and grace periods match
//! across `deploy/k8s/`, `deploy/compose.yaml` and both Dockerfiles.

use coevo_tests::command;
use serde_yaml::Value;
use std::path::{Path, PathBuf};

fn deploy() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy")
}

fn read(name: &str) -> String {
    let path = deploy().join(name);
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Every YAML document of a file.
fn documents(name: &str) -> Vec<Value> {
    use serde::Deserialize;
    serde_yaml::Deserializer::from_str(&read(name))
        .map(|d| Value::deserialize(d).unwrap_or_else(|e| panic!("{name}: {e}")))
        .collect()
}

fn strings(v: &Value) -> Vec<String> {
    v.as_sequence()
        .map(|s| {
            s.iter()
                .map(|x| match x {
                    Value::String(s) => s.clone(),
                    other => serde_yaml::to_string(other).unwrap().trim().to_string(),
                })
                .collect()
        })
        .unwrap_or_default()
}

/// The command lines a container runs: its command + args, with `sh -c` scripts split
/// into the commands they `exec`.
fn command_lines(entry: &[String], args: &[String]) -> Vec<Vec<String>> {
    let argv: Vec<String> = entry.iter().chain(args).cloned().collect();
    if argv.len() >= 3 && argv[0] == "/bin/sh" && argv[1] == "-c" {
        let script = argv[2].replace("\\\n", " ");
        return script
            .lines()
            .filter_map(|l| l.trim().strip_prefix("exec "))
            .map(|l| {
                l.split_whitespace()
                    .map(|w| w.trim_matches('"').to_string())
                    .collect()
            })
            .collect();
    }
    vec![argv]
}

/// The `--help` text of a binary (and subcommand).
fn help(argv: &[String]) -> String {
    let (bin, sub) = match argv[0].as_str() {
        "coevo" => ("coevo", argv.get(1).cloned()),
        "coevo-worker" => ("coevo-worker", None),
        other => panic!("unknown binary {other} in {argv:?}"),
    };
    let mut c = command(bin);
    if let Some(s) = &sub {
        c.arg(s);
    }
    let out = c.arg("--help").output().unwrap();
    assert!(out.status.success(), "{bin} {sub:?} --help failed");
    String::from_utf8(out.stdout).unwrap()
}

/// Checks every `--flag` of a command line against the binary's help.
fn check_flags(argv: &[String], origin: &str) -> usize {
    let text = help(argv);
    let mut n = 0;
    for flag in argv.iter().filter(|a| a.starts_with("--")) {
        let name = flag.split('=').next().unwrap();
        let listed = text
            .split(|c: char| c.is_whitespace() || c == ',' || c == '[' || c == ']')
            .any(|w| w == name);
        let program = if argv[0] == "coevo" {
            argv[..2].join(" ")
        } else {
            argv[0].clone()
        };
        assert!(
            listed,
            "{origin}: {name} is not an option of `{program} --help`"
        );
        n += 1;
    }
    n
}

fn flag_value<'a>(argv: &'a [String], flag: &str) -> Option<&'a str> {
    argv.iter()
        .position(|a| a == flag)
        .and_then(|i| argv.get(i + 1))
        .map(String::as_str)
}

fn port_of(addr: &str) -> u64 {
    addr.rsplit(':')
        .next()
        .unwrap()
        .trim_end_matches('/')
        .parse()
        .unwrap()
}

fn containers(doc: &Value) -> Vec<Value> {
    doc["spec"]["template"]["spec"]["containers"]
        .as_sequence()
        .cloned()
        .unwrap_or_default()
}

#[test]
fn kubernetes_manifests_match_the_binaries_and_the_image() {
    let coordinator = documents("k8s/coordinator.yaml");
    let workers = documents("k8s/workers.yaml");
    let secret = documents("k8s/secret.example.yaml");
    let dockerfile = read("Dockerfile");
    let runtime = read("Dockerfile.runtime");
    let mut checked = 0;

    // The coordinator: its commands' flags, its port, its token, its user.
    let service = coordinator
        .iter()
        .find(|d| d["kind"] == "Service")
        .expect("a Service");
    // A Job: it ends Completed when the study is done (the coordinator then exits 0), and
    // a failed pod is started again and resumes.
    let set = coordinator
        .iter()
        .find(|d| d["kind"] == "Job")
        .expect("the coordinator is a Job");
    assert_eq!(set["apiVersion"], "batch/v1");
    assert_eq!(
        set["spec"]["template"]["spec"]["restartPolicy"],
        "OnFailure"
    );
    assert!(set["spec"]["completions"].is_null() && set["spec"]["parallelism"].is_null());
    // One coordinator per database: no replacement pod while the old one still drains, and a
    // claim that one pod alone can mount.
    assert_eq!(set["spec"]["podReplacementPolicy"], "Failed");
    let claim = coordinator
        .iter()
        .find(|d| d["kind"] == "PersistentVolumeClaim")
        .expect("a volume claim for the database");
    assert_eq!(
        claim["spec"]["accessModes"].as_sequence().unwrap(),
        &vec![Value::from("ReadWriteOncePod")]
    );
    let data = set["spec"]["template"]["spec"]["volumes"]
        .as_sequence()
        .unwrap()
        .iter()
        .find(|v| v["name"] == "data")
        .expect("a data volume");
    assert_eq!(
        data["persistentVolumeClaim"]["claimName"],
        claim["metadata"]["name"]
    );
    let c = &containers(set)[0];
    // Probes on the coordinator's health service (its job port).
    for probe in ["readinessProbe", "livenessProbe"] {
        assert_eq!(
            c[probe]["grpc"]["port"], c["ports"][0]["containerPort"],
            "coordinator {probe}"
        );
    }
    let lines = command_lines(&strings(&c["command"]), &strings(&c["args"]));
    assert_eq!(lines.len(), 2, "a fresh start and a resume");
    for argv in &lines {
        assert_eq!(argv[..2], ["coevo".to_string(), "study".to_string()]);
        checked += check_flags(argv, "k8s/coordinator.yaml");
        let listen = port_of(flag_value(argv, "--listen").expect("--listen"));
        assert_eq!(listen, c["ports"][0]["containerPort"].as_u64().unwrap());
        assert_eq!(
            listen,
            service["spec"]["ports"][0]["targetPort"].as_u64().unwrap()
        );
        let token = flag_value(argv, "--token-file").unwrap();
        let mount = c["volumeMounts"]
            .as_sequence()
            .unwrap()
            .iter()
            .find(|m| token.starts_with(m["mountPath"].as_str().unwrap()))
            .expect("the token file is on a mounted volume");
        assert_eq!(mount["name"], "token");
        let db = flag_value(argv, "--db").unwrap();
        assert!(
            db.starts_with("/data/"),
            "the database is on the data volume"
        );
        // A stop before the end fails the pod, so the Job starts it again (it resumes).
        assert_eq!(flag_value(argv, "--exit-code-on-stop"), Some("75"));
        // A stop drains: the grace period outlasts the drain.
        let drain: u64 = flag_value(argv, "--drain-timeout-secs")
            .expect("--drain-timeout-secs")
            .parse()
            .unwrap();
        let grace = set["spec"]["template"]["spec"]["terminationGracePeriodSeconds"]
            .as_u64()
            .expect("a termination grace period");
        assert!(
            grace > drain,
            "the coordinator's grace period ({grace} s) outlasts its drain ({drain} s)"
        );
    }
    let secret_key = secret[0]["stringData"]
        .as_mapping()
        .or_else(|| secret[0]["data"].as_mapping())
        .unwrap()
        .keys()
        .next()
        .unwrap()
        .as_str()
        .unwrap()
        .to_string();
    assert_eq!(format!("/secrets/{secret_key}"), "/secrets/token");
    // The Secret is an example that cannot work by accident: its token is empty, and an
    // empty token file is refused.
    assert!(!deploy().join("k8s/secret.yaml").exists());
    assert_eq!(secret[0]["stringData"]["token"], "");
    let dir = tempfile::tempdir().unwrap();
    let empty = dir.path().join("token");
    std::fs::write(&empty, "").unwrap();
    let refused = coevo_tests::coevo(&[
        "run",
        "--preset",
        "smoke",
        "--db",
        &dir.path().join("x.sqlite").to_string_lossy(),
        "--listen",
        "127.0.0.1:0",
        "--token-file",
        &empty.to_string_lossy(),
    ]);
    assert!(!refused.status.success());
    assert!(
        String::from_utf8_lossy(&refused.stderr).contains("empty"),
        "{}",
        String::from_utf8_lossy(&refused.stderr)
    );
    assert_eq!(
        set["spec"]["template"]["spec"]["securityContext"]["runAsUser"],
        10001
    );

    // The workers: a work-queue Job (pods exit 0 when the study is complete, and the Job
    // then completes), flags, the coordinator's address, probes, grace period, user, CPU
    // requests equal to limits (the slots come from the limit).
    let deployment = &workers[0];
    assert_eq!(deployment["kind"], "Job");
    assert!(deployment["spec"]["parallelism"].as_u64().unwrap() >= 1);
    assert!(
        deployment["spec"]["completions"].is_null(),
        "work queue: the first pod to finish ends the Job"
    );
    assert_eq!(
        deployment["spec"]["template"]["spec"]["restartPolicy"],
        "OnFailure"
    );
    let w = &containers(deployment)[0];
    let argv: Vec<String> = std::iter::once("coevo-worker".to_string())
        .chain(strings(&w["args"]))
        .collect();
    assert!(
        w["command"].is_null(),
        "the image's entry point (coevo-worker) runs"
    );
    checked += check_flags(&argv, "k8s/workers.yaml");
    assert_eq!(
        flag_value(&argv, "--exit-code-on-stop"),
        Some("75"),
        "a drained worker pod fails, so the work-queue Job replaces it"
    );
    // A pod that missed the study's end (cut off when it completed) succeeds once the
    // coordinator has been gone long enough, so the Job completes instead of restarting it
    // for ever; long enough that a coordinator pod being replaced is not taken for gone.
    // (deploy/test-containers.sh runs a worker container with these arguments.)
    assert_eq!(
        flag_value(&argv, "--exit-code-on-gone"),
        Some("0"),
        "a worker that missed the end must succeed, or the Job never completes"
    );
    let gone: u64 = flag_value(&argv, "--coordinator-gone-secs")
        .unwrap()
        .parse()
        .unwrap();
    assert!(
        gone >= 600,
        "a replaced coordinator pod (volume attach, image pull) may take minutes: {gone} s"
    );
    let target = flag_value(&argv, "--coordinator").unwrap();
    assert_eq!(
        target,
        format!(
            "http://{}:{}",
            service["metadata"]["name"].as_str().unwrap(),
            service["spec"]["ports"][0]["port"].as_u64().unwrap()
        )
    );
    let health = port_of(flag_value(&argv, "--health-listen").unwrap());
    assert_eq!(health, w["ports"][0]["containerPort"].as_u64().unwrap());
    assert_eq!(health, w["livenessProbe"]["grpc"]["port"].as_u64().unwrap());
    assert_eq!(
        health,
        w["readinessProbe"]["grpc"]["port"].as_u64().unwrap()
    );
    assert_eq!(
        w["livenessProbe"]["grpc"]["service"].as_str().unwrap(),
        coevo_worker::health::LIVENESS
    );
    assert!(
        w["readinessProbe"]["grpc"]["service"].is_null(),
        "readiness is the \"\" service"
    );
    let drain: u64 = flag_value(&argv, "--drain-timeout-secs")
        .unwrap()
        .parse()
        .unwrap();
    let grace = deployment["spec"]["template"]["spec"]["terminationGracePeriodSeconds"]
        .as_u64()
        .unwrap();
    assert!(
        grace > drain,
        "the grace period ({grace} s) outlasts the drain ({drain} s)"
    );
    assert_eq!(
        deployment["spec"]["template"]["spec"]["securityContext"]["runAsUser"],
        10001
    );

    for (name, c) in [("coordinator", c), ("worker", w)] {
        let r = &c["resources"];
        assert!(!r["limits"]["cpu"].is_null(), "{name}: a CPU limit");
        assert_eq!(r["requests"]["cpu"], r["limits"]["cpu"], "{name}: CPU");
        assert_eq!(
            r["requests"]["memory"], r["limits"]["memory"],
            "{name}: memory"
        );
    }

    // One image, as the images are built.
    for img in [&c["image"], &w["image"]] {
        assert_eq!(img, "coevo:latest");
    }
    assert!(read("build-images.sh").contains("IMAGE=${COEVO_IMAGE:-coevo:latest}"));
    for (name, text) in [
        ("Dockerfile", &dockerfile),
        ("Dockerfile.runtime", &runtime),
    ] {
        assert!(
            text.contains("/usr/local/bin/"),
            "{name}: binaries in /usr/local/bin"
        );
        assert!(text.contains("USER 10001"), "{name}: runs as 10001");
        assert!(text.contains("ENTRYPOINT [\"coevo-worker\"]"), "{name}");
        assert!(text.contains("EXPOSE 50051 50052"), "{name}");
        assert!(
            text.contains(&format!("\"--check-health\", \"127.0.0.1:{health}\"")),
            "{name}: the health check probes the worker's health port"
        );
    }
    assert!(checked >= 12, "{checked} flags checked");
}

#[test]
fn the_compose_file_matches_the_binaries() {
    let compose = &documents("compose.yaml")[0];
    let services = &compose["services"];
    let mut checked = 0;
    let c = &services["coordinator"];
    let lines = command_lines(&strings(&c["entrypoint"]), &strings(&c["command"]));
    assert_eq!(lines.len(), 2, "a fresh start and a resume");
    let coordinator_grace: u64 = c["stop_grace_period"]
        .as_str()
        .expect("the coordinator's stop_grace_period")
        .trim_end_matches('s')
        .parse()
        .unwrap();
    for argv in &lines {
        checked += check_flags(argv, "compose.yaml coordinator");
        // `logs -f coordinator` shows the progress lines.
        assert!(
            !argv.iter().any(|a| a == "--quiet"),
            "the compose coordinator must not be --quiet"
        );
        assert_eq!(port_of(flag_value(argv, "--listen").unwrap()), 50051);
        let drain: u64 = flag_value(argv, "--drain-timeout-secs")
            .expect("--drain-timeout-secs")
            .parse()
            .unwrap();
        assert!(
            coordinator_grace > drain,
            "the coordinator's stop grace outlasts its drain"
        );
    }
    let w = &services["worker"];
    let argv: Vec<String> = std::iter::once("coevo-worker".to_string())
        .chain(strings(&w["command"]))
        .collect();
    checked += check_flags(&argv, "compose.yaml worker");
    assert_eq!(
        flag_value(&argv, "--coordinator"),
        Some("http://coordinator:50051")
    );
    for (name, s) in [("coordinator", c), ("worker", w)] {
        let test = strings(&s["healthcheck"]["test"]);
        assert_eq!(test[0], "CMD", "{name}");
        checked += check_flags(&test[1..], &format!("compose.yaml {name} healthcheck"));
    }
    let drain: u64 = flag_value(&argv, "--drain-timeout-secs")
        .unwrap()
        .parse()
        .unwrap();
    let grace: u64 = w["stop_grace_period"]
        .as_str()
        .unwrap()
        .trim_end_matches('s')
        .parse()
        .unwrap();
    assert!(grace > drain);
    assert_eq!(
        w["depends_on"]["coordinator"]["condition"],
        "service_healthy"
    );
    assert!(checked >= 10, "{checked} flags checked");
}

#[test]
fn the_build_context_leaves_out_builds_databases_and_the_token() {
    let ignore = std::fs::read_to_string(deploy().join("../.dockerignore"))
        .expect("a .dockerignore at the root (the context of deploy/Dockerfile)");
    let lines: Vec<&str> = ignore.lines().map(str::trim).collect();
    for needed in [
        "target/",
        "**/target/",
        "*.sqlite",
        "**/*.sqlite",
        "**/*.sqlite-wal",
        "deploy/token",
        "**/*.pem",
        ".git/",
    ] {
        assert!(lines.contains(&needed), ".dockerignore lacks {needed}");
    }
}

/// The image's health check probes the worker's health port, and the image sets the
/// variable that makes a worker serve it there however it is started (a plain
/// `docker run coevo:latest --coordinator ...` gives no --health-listen).
#[test]
fn the_image_health_check_works_for_a_worker_started_with_only_its_coordinator() {
    for name in ["Dockerfile", "Dockerfile.runtime"] {
        let text = read(name);
        assert!(
            text.contains("ENV COEVO_HEALTH_LISTEN=0.0.0.0:50052"),
            "{name}: the health port is served by default"
        );
        assert!(
            text.contains("\"--check-health\", \"127.0.0.1:50052\""),
            "{name}"
        );
    }
    // The variable alone (no flag) serves the health service; liveness answers even before
    // the coordinator is reached, readiness only once registered.
    let port = coevo_tests::free_port();
    let nowhere = coevo_tests::free_port();
    let mut worker = command("coevo-worker")
        .args(["--coordinator", &format!("http://127.0.0.1:{nowhere}")])
        .env("COEVO_HEALTH_LISTEN", format!("127.0.0.1:{port}"))
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let probe = |liveness: bool| {
        let mut c = command("coevo-worker");
        c.args(["--check-health", &format!("127.0.0.1:{port}")]);
        if liveness {
            c.arg("--liveness");
        }
        c.env_remove("COEVO_HEALTH_LISTEN")
            .status()
            .unwrap()
            .success()
    };
    let live = coevo_tests::wait_until(std::time::Duration::from_secs(20), || probe(true));
    let ready = probe(false);
    let _ = worker.kill();
    let _ = worker.wait();
    assert!(
        live,
        "the worker did not serve its health service from the variable"
    );
    assert!(!ready, "a worker that reached no coordinator is not ready");
}
