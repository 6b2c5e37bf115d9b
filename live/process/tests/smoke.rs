//! The `bess-live` binary on its own: it explains itself and refuses a bad
//! scenario with exit code 2. (Also makes `cargo test` build the binary the
//! end-to-end tests in the root package spawn.)

use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_bess-live");

#[test]
fn help_explains_the_observer_and_exits_0() {
    let out = Command::new(BIN)
        .arg("--help")
        .output()
        .expect("bess-live runs");
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for flag in [
        "--run-id",
        "--scenario",
        "--addr",
        "--rate-hz",
        "--dashboard",
    ] {
        assert!(text.contains(flag), "{flag} missing from:\n{text}");
    }
    assert!(text.contains("127.0.0.1"), "{text}");
}

#[test]
fn a_missing_scenario_file_exits_2_naming_it() {
    let out = Command::new(BIN)
        .args(["--scenario", "/nonexistent/bess.toml", "--run-id", "smoke"])
        .output()
        .expect("bess-live runs");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/bess.toml"));
}
