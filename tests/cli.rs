//! The `bess-hil` binary as a user runs it: check, sim with --json, errors, help.

mod common;

use std::process::Command;

fn bess_hil(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_bess-hil"))
        .args(args)
        .output()
        .expect("run bess-hil")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

#[test]
fn check_prints_the_graph_summary() {
    let out = bess_hil(&["check", "case4-12-bess"]);
    let s = text(&out.stdout);
    assert!(out.status.success(), "{s}{}", text(&out.stderr));
    assert!(s.contains("batteries        12"), "{s}");
    assert!(s.contains("diameter         6"), "{s}");
    assert!(s.contains("λmax(L)          4.0000"), "{s}");
    assert!(s.contains("limit"), "{s}");
    // The file's spellings, rounded figures, the agents and the planned timeline.
    let out = bess_hil(&["check", "fault-kill-restart"]);
    let s = text(&out.stdout);
    assert!(out.status.success(), "{s}{}", text(&out.stderr));
    assert!(
        s.contains("real-time factor 360.0× (360.0 s of simulated"),
        "{s}"
    );
    assert!(
        s.contains(r#"mode = "event", protocol = "certified""#),
        "{s}"
    );
    assert!(
        s.contains("agents           bess-agent for every battery"),
        "{s}"
    );
    assert!(
        s.contains("kill battery 2  [planned]; back at tick 10000"),
        "{s}"
    );
}

#[test]
fn a_scenario_where_the_live_address_goes_is_recognised() {
    let out = bess_hil(&["run", "--live", "default"]);
    let err = text(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("\"default\" is a scenario, not an address: did you mean `bess-hil run default --live`?"),
        "{err}"
    );
}

#[test]
fn bad_scenario_fails_with_the_field_named_and_no_backtrace() {
    let dir = std::env::temp_dir().join(format!("bess-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let file = dir.join("bad.toml");
    let text_in = std::fs::read_to_string(common::scenario_path("default")).expect("default");
    std::fs::write(&file, text_in.replacen("soc0 = 0.9", "soc0 = 7.0", 1)).expect("write");
    let out = Command::new(env!("CARGO_BIN_EXE_bess-hil"))
        .args(["sim", file.to_str().expect("utf-8 path")])
        .env("RUST_BACKTRACE", "1")
        .output()
        .expect("run");
    let err = text(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("bad.toml") && err.contains("battery[0].soc0") && err.contains('7'),
        "{err}"
    );
    assert!(!err.contains("Stack backtrace"), "{err}");
    let missing = bess_hil(&["check", "no-such-scenario"]);
    assert_eq!(missing.status.code(), Some(2));
    assert!(text(&missing.stderr).contains("no built-in scenario"));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn sim_writes_a_json_report_named_after_its_quantities() {
    let out_file = std::env::temp_dir().join(format!("bess-report-{}.json", std::process::id()));
    let out = bess_hil(&[
        "sim",
        "default",
        "--quiet",
        "--json",
        out_file.to_str().expect("utf-8"),
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(text(&out.stdout).contains("funnel ratio max"));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out_file).expect("json written"))
            .expect("valid JSON");
    let power = &json["estimators"][0];
    assert_eq!(power["estimator"], "power");
    for field in [
        "funnel_ratio_max",
        "steady_error",
        "steady_bound",
        "min_inter_event_time_s",
        "events",
    ] {
        assert!(!power[field].is_null(), "missing {field}");
    }
    assert_eq!(json["non_finite_values"], 0);
    std::fs::remove_file(&out_file).ok();
}

#[test]
fn every_message_is_logged_with_its_time_and_matches_the_report() {
    let dir = std::env::temp_dir().join(format!("bess-msgs-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let (csv, json) = (dir.join("m.csv"), dir.join("r.json"));
    let out = bess_hil(&[
        "sim",
        "default",
        "--quiet",
        "--messages",
        csv.to_str().expect("utf-8"),
        "--json",
        json.to_str().expect("utf-8"),
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let log = std::fs::read_to_string(&csv).expect("csv written");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).expect("json")).expect("json");
    let mut rows = log.lines();
    assert_eq!(
        rows.next(),
        Some("sent_tick,time_h,from,to,estimator,kind,seq,cause")
    );
    let rows: Vec<Vec<&str>> = rows.map(|l| l.split(',').collect()).collect();
    for est in report["estimators"].as_array().expect("estimators") {
        for d in est["events"].as_array().expect("events") {
            let (from, to) = (d["from"].to_string(), d["to"].to_string());
            let edge: Vec<&Vec<&str>> = rows
                .iter()
                .filter(|r| {
                    r[2] == from && r[3] == to && r[4] == est["estimator"].as_str().unwrap_or("")
                })
                .collect();
            assert_eq!(
                edge.len() as u64,
                d["messages_on_wire"].as_u64().unwrap_or(u64::MAX),
                "{}→{}",
                d["from"],
                d["to"]
            );
            // Events are the trigger's (and the guard's) decisions, not start-up,
            // answers or retries.
            let decisions = edge
                .iter()
                .filter(|r| matches!(r[7], "trigger" | "guard"))
                .count();
            assert_eq!(
                decisions as u64,
                d["events"].as_u64().unwrap_or(u64::MAX),
                "{}→{}",
                d["from"],
                d["to"]
            );
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn compare_prints_one_table_and_draws_one_figure() {
    let dir = std::env::temp_dir().join(format!("bess-compare-{}", std::process::id()));
    let out = bess_hil(&[
        "compare",
        "default",
        "--quiet",
        "--out",
        dir.to_str().expect("utf-8"),
    ]);
    let s = text(&out.stdout);
    assert!(out.status.success(), "{s}{}", text(&out.stderr));
    for variant in ["continuous", "ideal", "certified", "exchange", "node"] {
        assert!(
            s.lines().any(|l| l.starts_with(variant)),
            "no row for {variant}: {s}"
        );
    }
    assert!(s.contains("certificate C < 1 and its premises held"), "{s}");
    let json: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("compare.json")).expect("compare.json"),
    )
    .expect("json");
    assert_eq!(json["rows"].as_array().map(Vec::len), Some(5));
    for f in ["compare.png", "compare.svg"] {
        let len = std::fs::metadata(dir.join(f)).map(|m| m.len()).unwrap_or(0);
        assert!(len > 10_000, "{f}: {len} bytes");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn help_explains_the_commands() {
    let out = bess_hil(&["--help"]);
    let s = text(&out.stdout);
    assert!(
        s.contains("check") && s.contains("sim") && s.contains("built-in"),
        "{s}"
    );
}
