//! Agents that are not ours (agent/CONTRACT.md), end to end with the real
//! launcher, plant and recorder: our own `bess-agent` started as an external
//! program, the Python package's no-cooperation agent next to three Rust agents,
//! and broken programs (tests/agents/*.py), each named in a clear error.

mod common;

use common::{processes_of, python_ready, shm_files_of, text, Scratch};
use std::path::Path;

fn report(dir: &Path) -> serde_json::Value {
    let s = std::fs::read_to_string(dir.join("report.json")).expect("report.json");
    serde_json::from_str(&s).expect("valid JSON")
}

/// `bess-hil run SCENARIO` with `program` as one battery's agent (`ID=COMMAND`).
fn run_with(
    scenario: &str,
    mode: &str,
    ticks: &str,
    run_id: &str,
    program: &str,
    dir: &Path,
) -> std::process::Output {
    common::bess_hil(&[
        "run",
        scenario,
        "--mode",
        mode,
        "--ticks",
        ticks,
        "--run-id",
        run_id,
        "--agent-program",
        program,
        "--out",
        dir.to_str().unwrap_or_default(),
    ])
}

fn assert_nothing_left(id: &str) {
    assert!(
        processes_of(id).is_empty(),
        "orphans: {:?}",
        processes_of(id)
    );
    assert!(shm_files_of(id).is_empty(), "left: {:?}", shm_files_of(id));
}

#[test]
fn bess_agent_started_as_an_external_program_is_bit_identical_to_sim() {
    let _one = common::machine::alone();
    let dir = Scratch::new("extself");
    let agent = Path::new(env!("CARGO_BIN_EXE_bess-hil")).with_file_name("bess-agent");
    let override_ = format!("3={}", agent.display());
    let out = run_with(
        "case1-event",
        "lockstep",
        "20000",
        "extself",
        &override_,
        &dir,
    );
    assert!(
        out.status.success(),
        "{}{}",
        text(&out.stdout),
        text(&out.stderr)
    );
    let r = report(&dir);
    assert_eq!(r["agents"][2]["external"], true, "{}", r["agents"]);
    assert!(dir.join("agent-3-contract.json").exists());
    // Against sim over the same 20 000 ticks.
    let v = common::load_with("case1-event", |s| {
        s.time.horizon = 20_000.0 * s.time.step;
    });
    let mut sim = serde_json::to_value(common::run(&v)).expect("json");
    let mut got = r.clone();
    for o in [&mut sim, &mut got] {
        if let Some(o) = o.as_object_mut() {
            for k in [
                "timing",
                "recording",
                "schedulability",
                "agents",
                "scenario",
                "coverage",
            ] {
                o.remove(k);
            }
        }
    }
    assert_eq!(got, sim);
    assert_nothing_left("extself");
}

#[test]
fn the_python_no_cooperation_agent_runs_next_to_three_rust_agents_in_real_time() {
    let _one = common::machine::alone();
    if !python_ready() {
        return;
    }
    let dir = Scratch::new("pymix");
    let out = run_with(
        "default",
        "realtime",
        "3000",
        "pymix",
        "2=python3 agent/python/examples/no_cooperation.py",
        &dir,
    );
    let (stdout, stderr) = (text(&out.stdout), text(&out.stderr));
    // The run completes; a battery that does not cooperate breaks the funnel claims
    // on its edges, which the report says (exit 1), not a process failure.
    assert_eq!(out.status.code(), Some(1), "{stdout}{stderr}");
    assert!(stderr.contains("claims violated"), "{stderr}");
    assert!(
        stdout.contains("external agents: battery 2: python3"),
        "{stdout}"
    );
    let r = report(&dir);
    assert_eq!(r["coverage"]["complete"], true, "{}", r["coverage"]);
    assert!(
        r["failures"].as_array().is_none_or(|f| f.is_empty()),
        "{}",
        r["failures"]
    );
    // Battery 2 follows its own load: P_2(k) = D_2(k) at every tick it answered.
    let (log, _) = bess_hil::replay::load(&[dir.join("run.mcap")]).expect("the log decodes");
    let loads = common::measurements_of(&log, 2);
    let own: Vec<(u64, f64)> = common::setpoints_of(&log, 2)
        .iter()
        .map(|s| (s.header.tick, s.power))
        .collect();
    assert!(
        own.len() >= 2_900,
        "battery 2 answered {} of 3000 ticks",
        own.len()
    );
    for (k, p) in &own {
        assert_eq!(Some(p), loads.get(k).map(|m| &m.load), "tick {k}");
    }
    let late = &r["timing"]["late_setpoints"][1];
    println!(
        "mixed realtime run: Python agent answered {} of 3000 ticks, {} late; p99 lateness {} µs",
        own.len(),
        late,
        r["timing"]["lateness_p99_us"]
    );
    assert_nothing_left("pymix");
}

/// One broken program as battery 2 of a short lockstep run: its exit code, stdout,
/// stderr and report.
fn broken(tag: &str, script: &str) -> (Option<i32>, String, String, serde_json::Value) {
    let dir = Scratch::new(tag);
    let program = format!("2=python3 tests/agents/{script}");
    let out = run_with("default", "lockstep", "500", tag, &program, &dir);
    assert_nothing_left(tag);
    let r = report(&dir);
    (out.status.code(), text(&out.stdout), text(&out.stderr), r)
}

#[test]
fn broken_agent_programs_are_named_and_leave_nothing_behind() {
    let _one = common::machine::alone();
    if !python_ready() {
        return;
    }
    // Exits at once: the run cannot start, and says which agent and how.
    let (code, _, err, _) = broken("brexit", "exits_at_once.py");
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("agent 2 exited (exit code 7) before it announced itself"),
        "{err}"
    );
    // The wrong iceoryx2 type name: its own open fails, naming the service.
    let (code, _, err, _) = broken("brtype", "wrong_type_name.py");
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("opening bess/setpoint with payload bess_hil::NotASetpoint"),
        "{err}"
    );
    assert!(err.contains("IncompatibleTypes"), "{err}");
    // Never answers: after 5 s of silence it counts as dead; the others carry on
    // (their own plant deadline, 10 s, outlasts the plant's wait for it).
    let (code, out, err, r) = broken("brhang", "never_answers.py");
    let deaths = r["timing"]["agent_deaths"].to_string();
    assert!(deaths.contains("agent 2 hung"), "{deaths}\n{err}");
    // The plant SIGKILLs the hung process: that one failure, none of the others.
    let failures = r["failures"].as_array().cloned().unwrap_or_default();
    assert!(
        !failures.is_empty()
            && failures.iter().all(|f| f
                .as_str()
                .is_some_and(|f| f.starts_with("python3 never_answers.py (battery 2) "))),
        "{failures:?}\n{err}"
    );
    assert_eq!(r["coverage"]["complete"], true, "{}", r["coverage"]);
    assert_eq!(code, Some(8), "{out}{err}");
}

/// `bess-hil conformance` on a program; returns its stdout and exit code.
fn conformance(tag: &str, extra: &[&str], program: &[&str]) -> (Option<i32>, String) {
    let dir = Scratch::new(tag);
    let mut args = vec!["conformance", "--out", dir.to_str().unwrap_or_default()];
    args.extend_from_slice(extra);
    args.extend_from_slice(program);
    let out = common::bess_hil(&args);
    let stdout = text(&out.stdout);
    println!("{stdout}");
    (out.status.code(), stdout)
}

#[test]
fn bess_agent_passes_conformance_bit_identically() {
    let _one = common::machine::alone();
    let agent = Path::new(env!("CARGO_BIN_EXE_bess-hil")).with_file_name("bess-agent");
    let agent = agent.to_string_lossy().into_owned();
    let (code, out) = conformance("confself", &["--expect-identical"], &[&agent]);
    assert_eq!(code, Some(0), "{out}");
    for item in [
        "PASS        announced itself",
        "PASS        answered every measurement, once, in tick order: 2000 setpoints",
        "PASS        exited 0 when the plant said stop",
        "PASS        kept the ordering rule",
        "PASS        setpoints bit-identical to bess-agent: 2000 setpoints equal bit for bit",
        "PASS        answered in time (realtime)",
        "PASS        exits 3 when the plant is silent",
        "PASS        exits 5 on SIGTERM",
    ] {
        assert!(out.contains(item), "missing {item:?} in\n{out}");
    }
}

#[test]
fn the_python_examples_pass_conformance_and_a_broken_one_fails_naming_the_rule() {
    let _one = common::machine::alone();
    if !python_ready() {
        return;
    }
    let (code, out) = conformance(
        "confpy",
        &[],
        &["python3", "agent/python/examples/no_cooperation.py"],
    );
    assert_eq!(code, Some(0), "{out}");
    assert!(!out.contains("FAIL"), "{out}");
    let (code, out) = conformance(
        "confbad",
        &[],
        &["python3", "tests/agents/exits_at_once.py"],
    );
    assert_eq!(code, Some(1), "{out}");
    assert!(
        out.contains("FAIL        announced itself: no SetpointMsg with ready = 1 from battery 2 (contract §3"),
        "{out}"
    );
    assert!(out.contains("NOT CHECKED"), "{out}");
}

/// The line of conformance's output with its realtime item.
fn realtime_item(out: &str) -> &str {
    out.lines()
        .find(|l| l.contains("answered in time (realtime)"))
        .unwrap_or_else(|| panic!("no realtime item in\n{out}"))
}

/// The realtime item can fail: a program that keeps every rule but is too slow for
/// the plant's rate (it answers 2 ms after each measurement at 1 kHz) fails it in
/// all three of its runs, each judged against that run's own bess-agents, and
/// passes everything that does not depend on time.
#[test]
fn a_program_too_slow_for_the_tick_rate_fails_answered_in_time_in_every_run() {
    let _one = common::machine::alone();
    if !python_ready() {
        return;
    }
    let (code, out) = conformance(
        "confslow",
        &[],
        &["python3", "tests/agents/answers_slowly.py"],
    );
    assert_eq!(code, Some(1), "{out}");
    let line = realtime_item(&out);
    assert!(line.trim_start().starts_with("FAIL"), "{line}");
    assert!(
        line.contains("(run 3 of at most 3: the ones before failed with "),
        "a failed run is repeated, and the item says so: {line}"
    );
    // "N of 2000 setpoints late ... passes up to twice theirs + 1 % of ticks = A"
    let late: u64 = line
        .split("answered in time (realtime): ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("late count in {line}"));
    let allowed: u64 = line
        .split("1 % of ticks = ")
        .nth(1)
        .and_then(|r| r.split(|c: char| !c.is_ascii_digit()).next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("allowed count in {line}"));
    println!("slow program: {late} late, allowed {allowed}");
    assert!(late > allowed, "{line}");
    for item in [
        "PASS        announced itself",
        "PASS        exited 0 when the plant said stop",
        "PASS        exits 5 on SIGTERM",
    ] {
        assert!(out.contains(item), "missing {item:?} in\n{out}");
    }
}

/// A program that crashes mid-run fails the realtime item, named as a crash and
/// not run again (before, its few late setpoints up to the crash passed it: the
/// plant counts late setpoints only while a battery has a live agent).
#[test]
fn a_program_that_crashes_in_the_realtime_run_fails_answered_in_time() {
    let _one = common::machine::alone();
    if !python_ready() {
        return;
    }
    let (code, out) = conformance(
        "confcrash",
        &[],
        &["python3", "tests/agents/crashes_midway.py"],
    );
    assert_eq!(code, Some(1), "{out}");
    let line = realtime_item(&out);
    assert!(
        line.trim_start().starts_with("FAIL        answered in time (realtime): it crashed during the realtime run (exit code 9"),
        "{line}"
    );
    assert!(
        out.contains(
            "FAIL        exited 0 when the plant said stop: it crashed (exit code 9 at tick "
        ),
        "{out}"
    );
    assert!(
        !line.contains("(run 2 of"),
        "a crash is not retried: {line}"
    );
    assert!(
        out.contains("FAIL        answered every measurement, once, in tick order: only 500 of 2000 ticks answered"),
        "{out}"
    );
}

#[test]
fn the_python_estimator_port_allocates_by_pcal_on_its_own_estimates() {
    let _one = common::machine::alone();
    let selftest = std::process::Command::new("python3")
        .args(["agent/python/examples/estimator_step.py", "--self-test"])
        .output()
        .expect("python3");
    assert!(selftest.status.success(), "{}", text(&selftest.stderr));
    if !python_ready() {
        return;
    }
    let dir = Scratch::new("pyest");
    let out = run_with(
        "default",
        "lockstep",
        "1000",
        "pyest",
        "2=python3 agent/python/examples/estimator_step.py",
        &dir,
    );
    assert!(
        matches!(out.status.code(), Some(0) | Some(1)),
        "{}{}",
        text(&out.stdout),
        text(&out.stderr)
    );
    let (log, _) = bess_hil::replay::load(&[dir.join("run.mcap")]).expect("the log");
    let soc = common::measurements_of(&log, 2);
    let mine = common::setpoints_of(&log, 2);
    for s in &mine {
        let e = soc[&s.header.tick].soc;
        let pcal = bess_agent::allocation::allocate(
            bess_config::AllocationRule::Paper,
            0.1,
            1e-3,
            e,
            0.0,
            s.power_estimate,
            s.soc_estimate,
        );
        assert_eq!(s.power.to_bits(), pcal.to_bits(), "tick {}", s.header.tick);
    }
    // Battery 2 sends no edge message, so no certificate is computed on its edges:
    // the certified protocol's proof does not cover them.
    let stdout = text(&out.stdout);
    println!("{stdout}");
    assert!(!stdout.contains("funnel proven on every edge"), "{stdout}");
    assert!(
        stdout.contains(
            "certificate           NOT proven on edge 1–2, 2–3: no certificate was computed there"
        ),
        "{stdout}"
    );
    assert_nothing_left("pyest");
}
