//! The `bess-bridge` binary on its own: it explains itself, refuses a bad
//! scenario or a host the hosts file lacks with exit code 2. (Also makes `cargo
//! test` build the binaries the multi-host tests spawn.)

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
