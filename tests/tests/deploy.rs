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
    let secret = documents("k8s/secret.yaml");
    let dockerfile = read("Dockerfile");
    let runtime = read("Dockerfile.runtime");
    let mut checked = 0;

    // The coordinator: its commands' flags, its port, its token, its user.
    let service = coordinator
        .iter()
        .find(|d| d["kind"] == "Service")
        .expect("a Service");
    let set = coordinator
        .iter()
        .find(|d| d["kind"] == "StatefulSet")
        .expect("a StatefulSet");
    let c = &containers(set)[0];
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
    assert_eq!(
        set["spec"]["template"]["spec"]["securityContext"]["runAsUser"],
        10001
    );

    // The workers: flags, the coordinator's address, probes, grace period, user.
    let deployment = &workers[0];
    let w = &containers(deployment)[0];
    let argv: Vec<String> = std::iter::once("coevo-worker".to_string())
        .chain(strings(&w["args"]))
        .collect();
    assert!(
        w["command"].is_null(),
        "the image's entry point (coevo-worker) runs"
    );
    checked += check_flags(&argv, "k8s/workers.yaml");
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
