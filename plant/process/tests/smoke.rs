//! The `bess-plant` binary on its own: it explains itself and refuses a bad
//! scenario with exit code 2. (Also makes `cargo test` build the binary the
//! end-to-end tests in the root package spawn.)

use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_bess-plant");

#[test]
fn help_explains_the_agent_and_exits_0() {
    let out = Command::new(BIN)
        .arg("--help")
        .output()
        .expect("bess-plant runs");
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("--scenario") && text.contains("--run-id"),
        "{text}"
    );
}

#[test]
fn a_missing_scenario_file_exits_2_naming_it() {
    let out = Command::new(BIN)
        .args(["--scenario", "/nonexistent/bess.toml"])
        .output()
        .expect("bess-plant runs");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/bess.toml"));
}
