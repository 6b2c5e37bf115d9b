//! The multi-process runtime, end to end: the real `bess-hil run` launcher starting
//! the real `bess-plant` and `bess-agent` binaries over real iceoryx2 shared memory.

mod common;

use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use common::{pids_of, processes_of, shm_files_of, text, Scratch};

fn run(args: &[&str]) -> Output {
    common::bess_hil(args)
}

fn report(dir: &Path) -> serde_json::Value {
    let s = std::fs::read_to_string(dir.join("report.json")).expect("report.json");
    serde_json::from_str(&s).expect("valid JSON")
}

/// Starts `bess-hil run default` (realtime) in the background and waits until its
/// plant and 4 agents are up.
fn start_run(run_id: &str, dir: &Path, stderr: Stdio) -> std::process::Child {
    let child = Command::new(env!("CARGO_BIN_EXE_bess-hil"))
        .args([
            "run",
            "default",
            "--run-id",
            run_id,
            "--out",
            dir.to_str().unwrap_or(""),
        ])
        .stdout(Stdio::piped())
        .stderr(stderr)
        .spawn()
        .expect("spawn bess-hil run");
    let t0 = Instant::now();
    while processes_of(run_id).len() < 5 && t0.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(50));
    }
    child
}

fn sim_report(name: &str) -> serde_json::Value {
    serde_json::to_value(common::run(&common::load(name))).expect("serialize")
}

fn without_timing(mut v: serde_json::Value) -> serde_json::Value {
    if let Some(o) = v.as_object_mut() {
        o.remove("timing");
        o.remove("agents");
        o.remove("recording");
        o.remove("schedulability");
    }
    v
}

#[test]
fn lockstep_case1_is_bit_identical_to_sim() {
    let _machine = common::machine::shared();
    let dir = Scratch::new("lockstep");
    let out = run(&[
        "run",
        "case1-event",
        "--mode",
        "lockstep",
        "--run-id",
        "lockc1",
        "--out",
        dir.to_str().unwrap_or(""),
    ]);
    assert!(
        out.status.success(),
        "{}{}",
        text(&out.stdout),
        text(&out.stderr)
    );
    // Every setpoint of the run, bit for bit ({:?} prints the shortest exact form).
    let v = common::load("case1-event");
    let mut sim = bess_hil::Sim::new(&v);
    sim.setpoint_log = Some(Vec::new());
    while !sim.done() {
        sim.step();
    }
    let expected = common::setpoint_log_of(&mut sim);
    // The run's setpoints as the recorder logged them, in (tick, battery) order.
    let (log, files) = bess_hil::replay::load(&[dir.join("run.mcap")]).expect("a readable log");
    let got = common::logged_setpoints(&log);
    assert_eq!(got.len(), 4 * 90_000);
    common::assert_setpoints_identical(&got, &expected);
    // And the run's report (the launcher's, from the log) equals sim's.
    let mut sim_r = serde_json::to_value(sim.report()).expect("json");
    sim_r["scenario"] = serde_json::json!("case1-event");
    assert_eq!(without_timing(report(&dir)), sim_r);
    // So does the report recomputed from the recorded MCAP log alone.
    assert!(log.complete, "finished with summary and end magic");
    let replayed = bess_hil::replay::report(&log, &files).expect("replay");
    assert_eq!(
        without_timing(serde_json::to_value(&replayed).expect("json")),
        sim_r,
        "replay report from the log"
    );
    let recording = replayed.recording.as_ref().expect("recording figures");
    assert_eq!(recording.lost, 0, "{recording:?}");
    // Bytes per battery and tick, recounted from the log, and as the recorder said.
    let per = recording.bytes as f64 / (90_000.0 * 4.0);
    assert!(
        (recording.bytes_per_agent_tick - per).abs() < 1e-9,
        "{recording:?}"
    );
    let live = &report(&dir)["recording"]["bytes_per_agent_tick"];
    assert!(
        live.as_f64().is_some_and(|b| (b - per).abs() < 1.0),
        "{live}"
    );
    assert!(recording
        .channels
        .iter()
        .any(|c| c.topic == "bess/plant_tick" && c.messages == 90_000));
    // Every channel the recorder wrote is one of the bus's, and a logged one.
    for topic in log.channels.keys() {
        let c = bess_bus::Channel::parse(topic);
        assert!(
            c.is_some_and(|c| c.is_logged()),
            "{topic} is not a logged channel"
        );
    }
    let expected: Vec<String> = bess_bus::Channel::logged(&v)
        .iter()
        .map(|c| c.topic())
        .collect();
    let mut written: Vec<&String> = log.channels.keys().collect();
    written.sort();
    let mut expected_sorted: Vec<&String> = expected.iter().collect();
    expected_sorted.sort();
    assert_eq!(
        written, expected_sorted,
        "the recorder logs exactly Channel::logged"
    );
    assert!(log.metadata.contains_key("run_info") && log.metadata.contains_key("plant_timing"));
    let lost: u64 = log.metadata["recorder_stats"]
        .iter()
        .filter(|(k, _)| k.ends_with(".lost"))
        .map(|(_, v)| v.parse::<u64>().unwrap_or(1))
        .sum();
    assert_eq!(lost, 0, "no sample lost");
    // A lockstep log has no deadlines: a timing gate on it is not passed on its
    // lateness of 0, it fails as not evaluated; `run` refuses one up front.
    let gate = run(&[
        "timing",
        dir.join("run.mcap").to_str().unwrap_or(""),
        "--max-p99-lateness-us",
        "1",
    ]);
    assert_eq!(gate.status.code(), Some(6), "{}", text(&gate.stderr));
    assert!(
        text(&gate.stderr).contains("timing gates not evaluated: a lockstep run has no deadlines"),
        "{}",
        text(&gate.stderr)
    );
    let refused = run(&[
        "run",
        "default",
        "--mode",
        "lockstep",
        "--max-miss-rate",
        "0.5",
        "--out",
        dir.join("refused").to_str().unwrap_or(""),
    ]);
    assert_eq!(refused.status.code(), Some(2), "{}", text(&refused.stderr));
    assert!(
        text(&refused.stderr).contains("a lockstep run has none"),
        "{}",
        text(&refused.stderr)
    );
    assert!(
        !dir.join("refused").join("run.mcap").exists(),
        "nothing ran"
    );
    assert!(
        shm_files_of("lockc1").is_empty(),
        "{:?}",
        shm_files_of("lockc1")
    );
}

#[test]
fn lockstep_kill_and_restart_of_an_agent_process_matches_sim() {
    let _machine = common::machine::shared();
    // Agent 2 is SIGKILLed at 0.5 h and a fresh process started at 1.0 h.
    let dir = Scratch::new("killrestart");
    let out = run(&[
        "run",
        "fault-kill-restart",
        "--mode",
        "lockstep",
        "--run-id",
        "lockkill",
        "--out",
        dir.to_str().unwrap_or(""),
    ]);
    assert!(
        out.status.success(),
        "{}{}",
        text(&out.stdout),
        text(&out.stderr)
    );
    let r = report(&dir);
    assert_eq!(without_timing(r.clone()), sim_report("fault-kill-restart"));
    for e in r["estimators"].as_array().expect("estimators") {
        // Survivors kept their funnels; the two edges of agent 2 restarted theirs.
        assert!(e["funnel_ratio_max"].as_f64().unwrap_or(9.0) < 1.0);
        assert_eq!(e["guard"]["funnel_restarts"], 2);
    }
    assert_eq!(
        r["timing"]["agent_deaths"].as_array().map(Vec::len),
        Some(0),
        "the kill was planned"
    );
    assert!(shm_files_of("lockkill").is_empty());
}

#[test]
fn lockstep_with_lossy_links_matches_sim() {
    let _machine = common::machine::shared();
    // Faults are drawn from the seed per message, so the processes inject exactly
    // the drops, duplicates and delays the in-process runner does.
    let dir = Scratch::new("lossy");
    let out = run(&[
        "run",
        "fault-lossy-links",
        "--mode",
        "lockstep",
        "--run-id",
        "lossy",
        "--out",
        dir.to_str().unwrap_or(""),
    ]);
    assert!(
        out.status.success(),
        "{}{}",
        text(&out.stdout),
        text(&out.stderr)
    );
    let r = report(&dir);
    assert_eq!(without_timing(r.clone()), sim_report("fault-lossy-links"));
    assert!(
        r["estimators"][0]["link_faults"]["dropped"]
            .as_u64()
            .unwrap_or(0)
            > 50
    );
}

#[test]
fn realtime_kill_and_restart_survivors_keep_the_funnel() {
    let _machine = common::machine::alone();
    let dir = Scratch::new("rtkill");
    let out = run(&[
        "run",
        "fault-kill-restart",
        "--run-id",
        "rtkill",
        "--out",
        dir.to_str().unwrap_or(""),
    ]);
    assert!(
        out.status.success(),
        "{}{}",
        text(&out.stdout),
        text(&out.stderr)
    );
    let r = report(&dir);
    common::assert_funnel_held_json(&r);
    for e in r["estimators"].as_array().expect("estimators") {
        assert!(
            e["guard"]["funnel_restarts"].as_u64().unwrap_or(0) >= 2,
            "{}",
            e["guard"]
        );
    }
    // The restarted agent rejoined and the system converged like the deterministic
    // run. Real time differs from lockstep by the restarted process's start-up (its
    // battery idles until its first setpoint: ~0.1 s wall = 0.01 h ⇒ ≈ 1e-3 of SoC),
    // so the final SoC per battery must lie within 5e-3 of sim's.
    let sim = sim_report("fault-kill-restart");
    for (a, b) in r["depletion"]["final_soc"]
        .as_array()
        .expect("soc")
        .iter()
        .zip(sim["depletion"]["final_soc"].as_array().expect("soc"))
    {
        let (a, b) = (a.as_f64().unwrap_or(9.0), b.as_f64().unwrap_or(0.0));
        println!("final SoC {a:.6} vs sim {b:.6}");
        assert!((a - b).abs() < 5e-3, "final SoC {a} vs sim {b}");
    }
    assert_eq!(r["non_finite_values"], 0);
    assert!(processes_of("rtkill").is_empty());
    assert!(shm_files_of("rtkill").is_empty());
}

#[test]
fn a_sigkilled_run_never_blocks_the_next_one_with_the_same_id() {
    let _machine = common::machine::shared();
    let dir = Scratch::new("stale");
    let mut launcher = start_run("stale", &dir, Stdio::null());
    std::thread::sleep(Duration::from_millis(500));
    // SIGKILL everything: the launcher gets no chance to clean up.
    for pid in processes_of("stale") {
        // SIGKILL to processes of our own test run.
        bess_run::process::sys::signal(pid, bess_run::process::sys::SIGKILL);
    }
    // as above.
    bess_run::process::sys::signal(launcher.id(), bess_run::process::sys::SIGKILL);
    let _ = launcher.wait();
    let t0 = Instant::now();
    while !processes_of("stale").is_empty() && t0.elapsed() < Duration::from_secs(5) {
        std::thread::sleep(Duration::from_millis(20));
    }
    let out = run(&[
        "run",
        "default",
        "--mode",
        "lockstep",
        "--run-id",
        "stale",
        // The killed run's partial log is there: replacing it is asked for.
        "--force",
        "--out",
        dir.to_str().unwrap_or(""),
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert_eq!(without_timing(report(&dir)), sim_report("default"));
    assert!(
        shm_files_of("stale").is_empty(),
        "{:?}",
        shm_files_of("stale")
    );
}

#[test]
fn realtime_default_at_1khz_completes_with_its_report() {
    let _machine = common::machine::alone();
    let dir = Scratch::new("realtime");
    let started = Instant::now();
    let out = run(&[
        "run",
        "default",
        "--run-id",
        "rtdef",
        "--out",
        dir.to_str().unwrap_or(""),
    ]);
    let wall = started.elapsed();
    let stdout = text(&out.stdout);
    println!("{stdout}");
    assert!(out.status.success(), "{stdout}{}", text(&out.stderr));
    let r = report(&dir);
    let t = &r["timing"];
    assert_eq!(t["mode"], "realtime");
    assert_eq!(t["ticks"], 20_000);
    // 20 000 ticks at 1 kHz: the wall time is the schedule's, not as fast as
    // possible. The schedule is the plant's deadlines as recorded: 20 000 periods
    // plus those the skip policy jumped over after host stalls (4 000 to 14 000 of
    // them on a noisy day here), so the wall time is judged against it. (How many
    // it skipped is not bounded here: those are the run's deadline misses, which
    // its report shows and the timing tests judge against a bare loop.)
    let wall_s = t["wall_s"].as_f64().unwrap_or(0.0);
    let (ticks_log, _) = bess_hil::replay::load(&[dir.join("run.mcap")]).expect("the log");
    let deadlines: Vec<u64> =
        bess_recorder::messages::<bess_bus::PlantTickMsg>(&ticks_log, bess_bus::Channel::PlantTick)
            .expect("plant ticks")
            .iter()
            .map(|k| k.deadline_ns)
            .collect();
    let schedule_s = match (deadlines.first(), deadlines.last()) {
        (Some(a), Some(b)) => b.saturating_sub(*a) as f64 / 1e9,
        _ => 0.0,
    };
    println!("wall {wall_s:.2} s, schedule {schedule_s:.2} s");
    assert_eq!(deadlines.len(), 20_000, "one plant tick per tick");
    assert!(
        (schedule_s - 0.5..schedule_s + 2.0).contains(&wall_s),
        "wall {wall_s} s against a schedule of {schedule_s} s"
    );
    assert!(wall >= Duration::from_secs(19));
    // Late setpoints happen under host stalls, which make the plant miss its own
    // deadlines too (on this VM from 0.3 % of ticks on a quiet day to 27 % on a
    // noisy one): allowed are 2 000 (10 % of ticks, as on quiet days before), or on
    // a noisy day twice the plant's own misses in the same run + 1 % of ticks.
    let misses = t["deadline_misses"].as_u64().expect("deadline misses");
    let allowed = u64::max(2_000, 2 * misses + 20_000 / 100);
    for late in t["late_setpoints"].as_array().expect("late") {
        let late = late.as_u64().unwrap_or(u64::MAX);
        println!("late setpoints {late}, plant deadline misses {misses}, allowed {allowed}");
        assert!(
            late <= allowed,
            "late setpoints {late} > {allowed} (2 000, or 2 × {misses} misses + 1 % of ticks)"
        );
    }
    common::assert_funnel_held_json(&r);
    assert_eq!(r["non_finite_values"], 0);
    // Nominal load: the recorder lost nothing (sender sequence numbers have no gaps)
    // and has every plant measurement and agent setpoint.
    let log = bess_recorder::Log::read(&std::fs::read(dir.join("run.mcap")).expect("run.mcap"))
        .expect("log");
    let stats = &log.metadata["recorder_stats"];
    for (k, v) in stats.iter().filter(|(k, _)| k.ends_with(".lost")) {
        assert_eq!(v, "0", "{k}");
    }
    assert_eq!(stats["bess/measurement/1.messages"], "20001");
    assert!(stats["bess/setpoint.messages"].parse::<u64>().unwrap_or(0) >= 4 * 19_000);
    assert!(shm_files_of("rtdef").is_empty());
}

#[test]
fn a_sigkilled_recorder_leaves_a_log_readable_up_to_its_last_flush() {
    let _machine = common::machine::shared();
    let dir = Scratch::new("reckill");
    let launcher = start_run("reckill", &dir, Stdio::null());
    let measurements_in = |log: &bess_recorder::Log| {
        log.messages
            .iter()
            .filter(|m| m.topic == "bess/measurement/1")
            .count()
    };
    // Kill once the file on disk holds 2 s of plant measurements (by its content,
    // not by a wall-clock wait, which a loaded machine stretches).
    let t0 = Instant::now();
    let flushed_before_kill = loop {
        let on_disk = std::fs::read(dir.join("run.mcap"))
            .ok()
            .and_then(|b| bess_recorder::Log::read(&b).ok())
            .map_or(0, |log| measurements_in(&log));
        if on_disk >= 2_000 || t0.elapsed() > Duration::from_secs(15) {
            break on_disk;
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    assert!(
        flushed_before_kill >= 2_000,
        "{flushed_before_kill} flushed in 15 s"
    );
    let pid = *pids_of("reckill", &["bess-recorder"])
        .first()
        .expect("the recorder runs");
    // SIGKILL to the recorder of our own run.
    bess_run::process::sys::signal(pid, bess_run::process::sys::SIGKILL);
    let _ = launcher.wait_with_output();
    let bytes = std::fs::read(dir.join("run.mcap")).expect("run.mcap");
    let log = bess_recorder::Log::read(&bytes).expect("readable despite the missing end");
    assert!(!log.complete, "no summary: the writer was killed");
    // Everything that was on disk before the kill is still there.
    let measurements = measurements_in(&log);
    assert!(
        measurements >= flushed_before_kill,
        "{measurements} measurements survived, {flushed_before_kill} were flushed before the kill"
    );
    assert!(log.attachments.contains_key("scenario.toml"));
    // The recorder's totals are written when it finishes; its lag is then read
    // from the status samples it logged every 100 ms, not printed as 0.
    let recording = bess_hil::replay::recording_of(&log, &[dir.join("run.mcap")]);
    assert!(recording.unfinished);
    assert!(
        recording.lag_max_us > 0.0 && recording.backlog_max > 0,
        "{recording:?}"
    );
    // Sequence numbers of what survived are gap-free: nothing in the middle is lost.
    let seqs: Vec<u32> = log
        .messages
        .iter()
        .filter(|m| m.topic == "bess/measurement/1")
        .map(|m| m.sequence)
        .collect();
    assert!(
        seqs.windows(2).all(|w| w[1] == w[0] + 1),
        "gap in the surviving measurements"
    );
    // `recover` rewrites it complete (summary, indexes, end magic) with every
    // message that had been flushed, byte for byte.
    let fixed = dir.join("recovered.mcap");
    let out = run(&[
        "recover",
        dir.join("run.mcap").to_str().unwrap_or(""),
        fixed.to_str().unwrap_or(""),
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let fixed_bytes = std::fs::read(&fixed).expect("recovered.mcap");
    let summary = mcap::Summary::read(&fixed_bytes)
        .expect("a readable summary")
        .expect("a summary");
    assert_eq!(
        summary.stats.map(|s| s.message_count),
        Some(log.messages.len() as u64)
    );
    assert!(!summary.chunk_indexes.is_empty(), "indexed");
    let again = bess_recorder::Log::read(&fixed_bytes).expect("recovered log");
    assert!(again.complete);
    assert_eq!(again.messages.len(), log.messages.len());
    for (a, b) in again.messages.iter().zip(&log.messages) {
        assert_eq!(
            (&a.topic, a.sequence, a.log_time, a.publish_time, &a.data),
            (&b.topic, b.sequence, b.log_time, b.publish_time, &b.data)
        );
    }
    assert_eq!(again.attachments, log.attachments);
    // Its metadata, plus the mark that it was recovered from a file that ended
    // early: a replay of the complete file claims no more than of the cut one.
    let mut marked = again.metadata.clone();
    let mark = marked
        .remove(bess_recorder::RECOVERED)
        .expect("marked as recovered");
    assert_eq!(mark.get("complete").map(String::as_str), Some("false"));
    assert_eq!(marked, log.metadata);
    assert!(again.ended_early());
    let files = [dir.join("run.mcap")];
    let cut = bess_hil::replay::report(&log, &files).expect("replay of the cut log");
    let whole = bess_hil::replay::report(&again, std::slice::from_ref(&fixed))
        .expect("replay of the recovered log");
    assert_eq!(cut.coverage, whole.coverage);
    assert!(!whole.coverage.complete);
    assert!(whole.recording.as_ref().is_some_and(|r| r.unfinished));
}

#[test]
fn two_concurrent_runs_do_not_see_each_other() {
    let _machine = common::machine::shared();
    let (da, db) = (Scratch::new("iso-a"), Scratch::new("iso-b"));
    let spawn = |id: &str, dir: &Path| {
        Command::new(env!("CARGO_BIN_EXE_bess-hil"))
            .args([
                "run",
                "default",
                "--mode",
                "lockstep",
                "--run-id",
                id,
                "--out",
                dir.to_str().unwrap_or(""),
            ])
            .stdout(Stdio::null())
            .spawn()
            .expect("spawn")
    };
    let (mut a, mut b) = (spawn("isoa", &da), spawn("isob", &db));
    assert!(a.wait().expect("wait").success());
    assert!(b.wait().expect("wait").success());
    // Each saw exactly its own 4 agents: both reports equal the in-process one.
    let expected = sim_report("default");
    assert_eq!(without_timing(report(&da)), expected);
    assert_eq!(without_timing(report(&db)), expected);
}

#[test]
fn sigterm_stops_every_process_and_leaves_no_shared_memory() {
    let _machine = common::machine::shared();
    let dir = Scratch::new("sigterm");
    let mut launcher = start_run("sigterm", &dir, Stdio::piped());
    assert_eq!(processes_of("sigterm").len(), 5, "plant + 4 agents running");
    std::thread::sleep(Duration::from_secs(1));
    // signalling our own child.
    bess_run::process::sys::signal(launcher.id(), bess_run::process::sys::SIGTERM);
    let status = launcher.wait().expect("wait");
    let mut err = String::new();
    if let Some(mut e) = launcher.stderr.take() {
        use std::io::Read;
        let _ = e.read_to_string(&mut err);
    }
    assert_eq!(status.code(), Some(5), "{err}");
    assert!(err.contains("terminated"), "{err}");
    // The report of what happened up to the signal, marked partial, on stdout.
    let mut out = String::new();
    if let Some(mut o) = launcher.stdout.take() {
        use std::io::Read;
        let _ = o.read_to_string(&mut out);
    }
    assert!(out.contains("PARTIAL: claims cover ticks 0–"), "{out}");
    assert!(out.contains("terminated by a signal"), "{out}");
    assert!(
        processes_of("sigterm").is_empty(),
        "orphans: {:?}",
        processes_of("sigterm")
    );
    assert!(
        shm_files_of("sigterm").is_empty(),
        "{:?}",
        shm_files_of("sigterm")
    );
}

#[test]
fn plant_death_stops_every_agent_within_a_second_and_still_reports() {
    let _machine = common::machine::alone();
    let dir = Scratch::new("plantdeath");
    let launcher = start_run("plantdeath", &dir, Stdio::piped());
    std::thread::sleep(Duration::from_secs(1));
    let plant = *pids_of("plantdeath", &["bess-plant"])
        .first()
        .expect("the plant runs");
    // SIGKILL to the plant process of our own run.
    bess_run::process::sys::signal(plant, bess_run::process::sys::SIGKILL);
    let killed = Instant::now();
    let out = launcher.wait_with_output().expect("wait");
    let err = text(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("bess-plant failed (signal 9)"), "{err}");
    // The launcher told every agent at once (they did not wait out their deadline).
    for id in 1..=4 {
        assert!(
            err.contains(&format!("bess-agent {id}: exit code 5 (terminated)")),
            "{err}"
        );
    }
    assert!(
        killed.elapsed() < Duration::from_secs(4),
        "stopping took {:?}",
        killed.elapsed()
    );
    // What happened up to the crash, from the log, marked partial.
    let stdout = text(&out.stdout);
    assert!(
        stdout.contains("PARTIAL: claims cover ticks 0–"),
        "{stdout}"
    );
    let r = report(&dir);
    assert_eq!(r["coverage"]["complete"], false);
    assert!(
        r["coverage"]["reason"]
            .as_str()
            .is_some_and(|s| !s.is_empty()),
        "{r}"
    );
    assert!(
        processes_of("plantdeath").is_empty(),
        "orphans: {:?}",
        processes_of("plantdeath")
    );
    assert!(
        shm_files_of("plantdeath").is_empty(),
        "{:?}",
        shm_files_of("plantdeath")
    );
}

#[test]
fn bad_input_starts_no_process() {
    let _machine = common::machine::shared();
    let dir = Scratch::new("bad");
    let file = dir.with_extension("toml");
    let base = std::fs::read_to_string(common::scenario_path("default")).expect("default");
    std::fs::write(&file, base.replacen("k_r = 5.0", "k_r = 1.0", 1)).expect("write");
    let out = run(&[
        "run",
        file.to_str().unwrap_or(""),
        "--run-id",
        "badinput",
        "--out",
        dir.to_str().unwrap_or(""),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        text(&out.stderr).contains("estimator.power.k_r"),
        "{}",
        text(&out.stderr)
    );
    assert!(!dir.join("report.json").exists());
    assert!(processes_of("badinput").is_empty());
    std::fs::remove_file(&file).ok();
}

/// The launcher is the only builder of an agent's command line: an agent that a
/// scenario `restart` brings back gets the same real-time flags as the first one.
/// (Before, the plant built the restart's command line and dropped
/// `--agent-cpus/--fifo/--mlockall`: the new agent announced no controls.)
#[test]
fn a_restarted_agent_keeps_the_launchers_real_time_flags() {
    let _machine = common::machine::shared();
    let dir = Scratch::new("restartflags");
    let out = run(&[
        "run",
        "fault-kill-restart",
        "--mode",
        "lockstep",
        "--run-id",
        "rflags",
        "--agent-cpus",
        "1",
        "--out",
        dir.to_str().unwrap_or(""),
    ]);
    assert!(
        out.status.success(),
        "{}{}",
        text(&out.stdout),
        text(&out.stderr)
    );
    let (log, _) = bess_hil::replay::load(&[dir.join("run.mcap")]).expect("the log");
    let announced: Vec<bess_bus::SetpointMsg> =
        bess_recorder::messages::<bess_bus::SetpointMsg>(&log, bess_bus::Channel::Setpoint)
            .expect("setpoints")
            .into_iter()
            .filter(|s| s.ready != 0 && s.header.sender == 2)
            .collect();
    let mut pids: Vec<u32> = announced.iter().map(|s| s.pid).collect();
    pids.dedup();
    assert!(pids.len() >= 2, "agent 2 was restarted: {pids:?}");
    let affinity = bess_run::process::controls::AFFINITY;
    for s in &announced {
        assert_ne!(
            s.controls_requested & affinity,
            0,
            "agent 2 (pid {}) started without --cpu",
            s.pid
        );
    }
    assert!(processes_of("rflags").is_empty());
    assert!(shm_files_of("rflags").is_empty());
}

/// A run without a log measures none of the paper's claims: its report says so
/// for each, instead of printing the starting zeros as a held funnel and a proven
/// certificate.
#[test]
fn a_run_without_a_log_claims_no_funnel_and_no_certificate() {
    let _machine = common::machine::shared();
    let dir = Scratch::new("norec");
    let out = run(&[
        "run",
        "default",
        "--mode",
        "lockstep",
        "--ticks",
        "300",
        "--no-record",
        "--run-id",
        "norec",
        "--out",
        dir.to_str().unwrap_or(""),
    ]);
    let stdout = text(&out.stdout);
    let stderr = text(&out.stderr);
    assert!(out.status.success(), "{stdout}{stderr}");
    assert!(
        stderr.contains("verdict: PASS — all 300 ticks played; the paper's claims were not measured (--no-record"),
        "{stderr}"
    );
    assert_eq!(
        stdout
            .matches("funnel ratio max      not measured (no tick covered)")
            .count(),
        2,
        "both estimators: {stdout}"
    );
    assert_eq!(
        stdout
            .matches("certificate           not proven: no tick covered")
            .count(),
        2,
        "{stdout}"
    );
    assert!(
        !stdout.contains("held") && !stdout.contains("proven on"),
        "{stdout}"
    );
    assert!(
        shm_files_of("norec").is_empty(),
        "{:?}",
        shm_files_of("norec")
    );
}
