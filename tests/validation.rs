//! Validation: one test per error class, each checking that the message names the
//! file, the field and the value and says why; and no input makes it panic.

mod common;

use proptest::prelude::*;

fn base() -> String {
    std::fs::read_to_string(common::scenario_path("default")).expect("default scenario")
}

/// Validates `text` and returns the error message (panics if it validates).
fn error_of(text: &str) -> String {
    match bess_config::from_str(text, "test.toml") {
        Ok(_) => panic!("expected a validation error"),
        Err(e) => e.to_string(),
    }
}

fn replace(from: &str, to: &str) -> String {
    let b = base();
    assert!(b.contains(from), "base scenario lacks {from:?}");
    b.replacen(from, to, 1)
}

/// [`replace`] on `case1-event`, the event trigger (10) with the exchange protocol.
fn replace_in_exchange(from: &str, to: &str) -> String {
    let b = std::fs::read_to_string(common::scenario_path("case1-event")).expect("case1-event");
    assert!(b.contains(from), "case1-event lacks {from:?}");
    b.replacen(from, to, 1)
}

fn assert_mentions(msg: &str, parts: &[&str]) {
    assert!(msg.starts_with("test.toml"), "file not named: {msg}");
    for p in parts {
        assert!(msg.contains(p), "message lacks {p:?}:\n{msg}");
    }
}

#[test]
fn the_shipped_default_is_valid() {
    bess_config::from_str(&base(), "default.toml").expect("default validates");
}

#[test]
fn unknown_field_is_denied() {
    let msg = error_of(&replace(
        "soc_floor = 0.1",
        "soc_floor = 0.1\nsoc_flor = 0.2",
    ));
    assert_mentions(&msg, &["soc_flor", "unknown field"]);
}

#[test]
fn unknown_nested_field_is_denied() {
    let msg = error_of(&replace("k_r = 5.0", "k_r = 5.0\nkr = 5.0"));
    assert_mentions(&msg, &["kr", "unknown field"]);
}

#[test]
fn out_of_range_value() {
    let msg = error_of(&replace("soc0 = 0.9", "soc0 = 1.5"));
    assert_mentions(&msg, &["battery[0].soc0", "1.5", "[0, 1]"]);
    let msg = error_of(&replace("horizon = 2.0", "horizon = -1.0"));
    assert_mentions(&msg, &["time.horizon", "-1", "> 0"]);
}

#[test]
fn wrong_type_names_the_field() {
    let msg = error_of(&replace("horizon = 2.0", "horizon = \"two\""));
    assert_mentions(&msg, &["horizon"]);
}

#[test]
fn duplicate_battery_id() {
    let msg = error_of(&replace("id = 2", "id = 1"));
    assert_mentions(&msg, &["battery[1].id", "1", "duplicate"]);
}

#[test]
fn disconnected_graph() {
    let msg = error_of(&replace(
        "edges = [[1, 2], [2, 3], [3, 4]]",
        "edges = [[1, 2], [3, 4]]",
    ));
    assert_mentions(&msg, &["graph.edges", "disconnected", "[[1, 2], [3, 4]]"]);
}

#[test]
fn edge_to_unknown_battery() {
    let msg = error_of(&replace("[3, 4]]", "[3, 4], [4, 9]]"));
    assert_mentions(
        &msg,
        &["graph.edges[3]", "[4, 9]", "battery 9 does not exist"],
    );
}

#[test]
fn k_r_not_above_lambda() {
    let msg = error_of(&replace("k_r = 5.0", "k_r = 1.5"));
    assert_mentions(
        &msg,
        &["estimator.power.k_r", "1.5", "k_r > lambda", "lambda = 2"],
    );
}

#[test]
fn rho0_not_above_the_initial_disagreement_names_the_edge() {
    // SoC 0.85 vs 0.80 on edge 2–3 ⇒ disagreement 0.05 ≥ ρ0 = 0.04.
    let text = replace("rho0 = 0.1\n", "rho0 = 0.04\n");
    let msg = error_of(&text);
    assert_mentions(
        &msg,
        &[
            "estimator.soc.rho0",
            "0.04",
            "edge 2–3",
            "0.05000",
            "|E_2(0) − E_3(0)|",
        ],
    );
}

#[test]
fn step_above_the_stability_limit() {
    // Exchange protocol: 2-tick exchange delay ⇒ f = 2·sin(π/10); SoC limit
    // 0.618·ρ∞²/(k·λmax) = 2.41e-4.
    let msg = error_of(&replace_in_exchange("step = 1e-4", "step = 3e-4"));
    assert_mentions(
        &msg,
        &["time.step", "0.0003", "stability limit 2.414e-4", "2-tick"],
    );
    bess_config::from_str(
        &replace_in_exchange("step = 1e-4", "step = 2.4e-4"),
        "ok.toml",
    )
    .expect("just below the limit");
    // Certified (the default): 1-tick delay ⇒ f = 1, on the barrier's narrowest width
    // (1 − 2σ∞)ρ∞: SoC limit (0.98·0.002)²/(0.003·λmax) = 3.751e-4.
    let msg = error_of(&replace("step = 1e-4", "step = 4e-4"));
    assert_mentions(
        &msg,
        &["time.step", "0.0004", "stability limit 3.751e-4", "1-tick"],
    );
    bess_config::from_str(&replace("step = 1e-4", "step = 3.7e-4"), "ok.toml")
        .expect("just below the limit");
}

#[test]
fn period_must_be_whole_steps_and_c0_positive() {
    let msg = error_of(&replace(
        "mode = \"event\"",
        "mode = \"periodic\"\nperiod = 2.5e-4",
    ));
    assert_mentions(&msg, &["trigger.period", "whole number"]);
    let msg = error_of(&replace_in_exchange(
        "power = { c0 = 4.0",
        "power = { c0 = 0.0",
    ));
    assert_mentions(&msg, &["trigger.power.c0", "Zeno"]);
}

#[test]
fn events_out_of_order() {
    let text = format!(
        "{}\n[[event]]\nat = 1.0\naction = \"isolate\"\nbattery = 2\n\n[[event]]\nat = 0.5\naction = \"restore\"\nbattery = 2\n",
        base()
    );
    let msg = error_of(&text);
    assert_mentions(&msg, &["event[1].at", "0.5", "time order"]);
}

#[test]
fn event_state_errors() {
    let text = format!(
        "{}\n[[event]]\nat = 1.0\naction = \"restore\"\nbattery = 2\n",
        base()
    );
    assert_mentions(&error_of(&text), &["event[0].action", "not isolated"]);
    let text = format!(
        "{}\n[[event]]\nat = 1.0\naction = \"link_down\"\nlink = [1, 3]\n",
        base()
    );
    assert_mentions(
        &error_of(&text),
        &["event[0].link", "[1, 3]", "not an edge"],
    );
}

#[test]
fn mode_specific_fields() {
    let msg = error_of(&replace("mode = \"event\"", "mode = \"periodic\""));
    assert_mentions(&msg, &["trigger.period", "missing"]);
    let msg = error_of(&replace("mode = \"event\"", "mode = \"self\""));
    assert_mentions(&msg, &["trigger.power.h_bar", "missing", "eq. 19"]);
}

#[test]
fn all_problems_are_reported_at_once() {
    let text = base()
        .replace("soc0 = 0.9", "soc0 = 1.5")
        .replace("k_r = 5.0", "k_r = 1.0");
    match bess_config::from_str(&text, "test.toml") {
        Err(e) => assert!(e.problems().len() >= 3, "{e}"),
        Ok(_) => panic!("expected errors"),
    }
}

#[test]
fn csv_load_is_read_and_checked() {
    let dir = std::env::temp_dir().join(format!("bess-csv-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let scenario = dir.join("s.toml");
    let text = base().replacen(
        "{ kind = \"constant\", value = 0.1 },",
        "{ kind = \"csv\", file = \"load.csv\", column = \"kw\" },",
        1,
    );
    std::fs::write(&scenario, &text).expect("write");
    std::fs::write(dir.join("load.csv"), "time,kw\n0,0.1\n1,0.12\n2,0.09\n").expect("write");
    let v = bess_config::load(&scenario).expect("valid with the CSV");
    assert!(
        matches!(&v.scenario.batteries[0].load[0], bess_config::LoadTerm::Csv { points, .. } if points.len() == 3)
    );
    std::fs::write(dir.join("load.csv"), "time,kw\n0,0.1\n0,0.12\n").expect("write");
    let msg = bess_config::load(&scenario)
        .expect_err("non-increasing time")
        .to_string();
    assert!(
        msg.contains("battery[0].load[0].file") && msg.contains("strictly increase"),
        "{msg}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]
    /// No input panics: arbitrary bytes, and the default with one line replaced.
    #[test]
    fn arbitrary_input_never_panics(text in ".{0,400}") {
        let _ = bess_config::from_str(&text, "fuzz.toml");
    }

    #[test]
    fn mutated_default_never_panics(line in 0usize..60, junk in "[a-z_=0-9. \\[\\]\"-]{0,30}") {
        let b = base();
        let mut lines: Vec<&str> = b.lines().collect();
        if line < lines.len() { lines[line] = &junk; }
        let _ = bess_config::from_str(&lines.join("\n"), "fuzz.toml");
    }
}
