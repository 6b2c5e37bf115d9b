//! The `bess-bridge` binary on its own: it explains itself, refuses a bad
//! scenario or a host the hosts file lacks with exit code 2. (Also makes `cargo
//! test` build the binaries the multi-host tests spawn.) And `bess-bus-pingpong`, one
//! of the benchmark's baselines, on one host.

use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_bess-bridge");

fn repo(path: &str) -> String {
    format!("{}/../../{path}", env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn help_explains_the_bridge_and_exits_0() {
    let out = Command::new(BIN)
        .arg("--help")
        .output()
        .expect("bess-bridge runs");
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for flag in ["--scenario", "--hosts", "--host", "--run-id"] {
        assert!(text.contains(flag), "{flag} missing from:\n{text}");
    }
    assert!(
        text.contains("Listens only on this host's endpoint"),
        "{text}"
    );
}

#[test]
fn a_missing_scenario_or_an_unknown_host_exits_2_naming_it() {
    let out = Command::new(BIN)
        .args(["--scenario", "/nonexistent/bess.toml", "--hosts", "/x.toml"])
        .args(["--host", "b", "--run-id", "smoke"])
        .output()
        .expect("bess-bridge runs");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/bess.toml"));
    let out = Command::new(BIN)
        .args(["--scenario", &repo("config/scenarios/default.toml")])
        .args(["--hosts", &repo("config/hosts/default-two-hosts.toml")])
        .args(["--host", "z", "--run-id", "smoke"])
        .output()
        .expect("bess-bridge runs");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("no host \"z\""), "{err}");
}

/// `bess-bus-pingpong` (benchmark 7's bridges-alone figure) on one host: the echo
/// answers every round, the ping prints their percentiles, both exit on the stop,
/// and no iceoryx2 file of their namespace is left behind.
#[test]
fn the_bus_pingpong_answers_every_round_and_leaves_nothing() {
    let bin = env!("CARGO_BIN_EXE_bess-bus-pingpong");
    let run_id = format!("busping{}", std::process::id());
    let mut echo = Command::new(bin)
        .args(["echo", &run_id, "4", "4"])
        .stdout(std::process::Stdio::null())
        .spawn()
        .expect("echo starts");
    let ping = Command::new(bin)
        .args(["ping", &run_id, "4", "4", "200"])
        .output()
        .expect("ping runs");
    let echoed = echo.wait().expect("echo exits");
    let out = String::from_utf8_lossy(&ping.stdout);
    assert!(
        ping.status.success(),
        "{out}{}",
        String::from_utf8_lossy(&ping.stderr)
    );
    assert!(echoed.success(), "the echo ends on the stop: {echoed}");
    assert!(out.contains("\"rounds\": 200"), "{out}");
    let p50: f64 = out
        .split("\"p50_us\": ")
        .nth(1)
        .and_then(|r| r.split(',').next())
        .and_then(|v| v.parse().ok())
        .unwrap_or(0.0);
    assert!(p50 > 0.0, "{out}");
    let prefix = format!("bess_{run_id}_");
    for dir in ["/dev/shm", "/tmp/iceoryx2"] {
        let left: Vec<String> = walk(std::path::Path::new(dir))
            .into_iter()
            .filter(|n| n.contains(&prefix))
            .collect();
        assert!(left.is_empty(), "left in {dir}: {left:?}");
    }
}

/// Every file name under `dir`, at any depth.
fn walk(dir: &std::path::Path) -> Vec<String> {
    let mut names = Vec::new();
    for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let p = e.path();
        if p.is_dir() {
            names.extend(walk(&p));
        } else {
            names.push(p.to_string_lossy().into_owned());
        }
    }
    names
}
