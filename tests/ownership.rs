//! A run owns its id, its folder and its verdict: the real `bess-hil run` started
//! twice on one id and on one folder, SIGKILLed, and `bess-hil clean` beside a
//! live run, each judged by listing `/dev/shm` and `/tmp/iceoryx2` before and
//! after; the verdict lines of every way a run ends; agent programs named wrongly
//! or relative to their scenario.

mod common;

use common::procs::{Launcher, Reaped};
use common::{pids_of, processes_of, shm_files_of, text, Scratch};
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn bess_hil() -> Command {
    common::ensure_built();
    Command::new(env!("CARGO_BIN_EXE_bess-hil"))
}

/// `bess-hil run default ARGS` in the background, once its plant and 4 agents run.
fn start(run_id: &str, args: &[&str]) -> Launcher {
    let child = bess_hil()
        .args(["run", "default", "--run-id", run_id])
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn bess-hil run");
    let launcher = Launcher(Some(child));
    let t0 = Instant::now();
    while processes_of(run_id).len() < 5 && t0.elapsed() < Duration::from_secs(20) {
        std::thread::sleep(Duration::from_millis(50));
    }
    assert_eq!(
        processes_of(run_id).len(),
        5,
        "run {run_id} did not come up"
    );
    launcher
}

fn report(dir: &Path) -> serde_json::Value {
    let s = std::fs::read_to_string(dir.join("report.json")).expect("report.json");
    serde_json::from_str(&s).expect("valid JSON")
}

fn sigkill(pid: u32) {
    // SIGKILL to a launcher this test started.
    bess_run::process::sys::signal(pid, bess_run::process::sys::SIGKILL);
}

/// Waits until run `id` has no plant or agent process (they die with a killed
/// launcher by their parent-death signal).
fn wait_gone(id: &str) {
    let t0 = Instant::now();
    while !pids_of(id, &["bess-plant", "bess-agent", "bess-recorder"]).is_empty()
        && t0.elapsed() < Duration::from_secs(10)
    {
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(
        pids_of(id, &["bess-plant", "bess-agent", "bess-recorder"]).is_empty(),
        "run {id}'s processes outlived their launcher"
    );
}

/// The run ended with exit 0, a complete report and log, no iceoryx2 warning
/// but one notice: iceoryx2 cleans up any dead node it finds when a node is
/// made or dropped, and for one whose details are gone (a SIGKILLed process of
/// this or an earlier run) it falls back to its default config and says
/// "No config file was loaded" once per process; and nothing left.
fn assert_complete_and_clean(out: &Output, dir: &Path, id: &str) {
    let err = text(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{err}");
    let warnings = err
        .lines()
        .filter(|l| l.contains("[W]") && !l.contains("\"Config::global_config()\""))
        .count();
    assert!(
        !err.contains("static storage was already removed")
            && !err.contains("corrupted")
            && warnings == 0,
        "iceoryx2 warnings: {err}"
    );
    let r = report(dir);
    assert_eq!(r["coverage"]["complete"], true, "{}", r["coverage"]);
    let (log, _) = bess_hil::replay::load(&[dir.join("run.mcap")]).expect("the log");
    assert!(log.complete, "the log was finished");
    assert!(shm_files_of(id).is_empty(), "{:?}", shm_files_of(id));
}

#[test]
fn a_second_run_with_a_taken_id_is_refused_and_the_first_keeps_everything() {
    let _one = common::machine::alone();
    let id = format!("ownid{}", std::process::id());
    let (da, db) = (Scratch::new("ownid-a"), Scratch::new("ownid-b"));
    let first = start(
        &id,
        &["--ticks", "6000", "--out", da.to_str().unwrap_or("")],
    );
    let launcher = first.pid();
    let before = shm_files_of(&id);
    assert!(!before.is_empty());
    let second = bess_hil()
        .args([
            "run", "default", "--ticks", "2000", "--run-id", &id, "--out",
        ])
        .arg(&*db)
        .output()
        .expect("second run");
    let err = text(&second.stderr);
    println!("second run: {}", err.trim());
    assert_eq!(second.status.code(), Some(2), "{err}");
    assert!(
        err.contains(&format!(
            "run id {id} is in use by pid {launcher} (bess-hil run"
        )),
        "{err}"
    );
    assert!(!db.exists(), "the refused run created its folder");
    let gone: Vec<&String> = before.iter().filter(|f| !Path::new(f).exists()).collect();
    assert!(gone.is_empty(), "the refused run removed {gone:?}");
    let out = first.finish();
    assert_complete_and_clean(&out, &da, &id);
    assert_eq!(report(&da)["ticks"], 6000);
}

#[test]
fn a_folder_in_use_is_refused_and_a_finished_log_is_not_overwritten_silently() {
    let _one = common::machine::alone();
    let pid = std::process::id();
    let (ia, ib) = (format!("ownouta{pid}"), format!("ownoutb{pid}"));
    let dir = Scratch::new("ownout");
    let d = dir.to_str().unwrap_or("");
    let first = start(&ia, &["--ticks", "5000", "--out", d]);
    let second = bess_hil()
        .args([
            "run", "default", "--ticks", "2000", "--run-id", &ib, "--out", d,
        ])
        .output()
        .expect("second run");
    let err = text(&second.stderr);
    println!("second run: {}", err.trim());
    assert_eq!(second.status.code(), Some(2), "{err}");
    assert!(err.contains(&format!("is in use by run {ia}")), "{err}");
    assert!(shm_files_of(&ib).is_empty(), "{:?}", shm_files_of(&ib));
    let out = first.finish();
    assert_complete_and_clean(&out, &dir, &ia);
    let log = std::fs::read(dir.join("run.mcap")).expect("the first log");
    // A third run on the finished folder is refused, naming what is there ...
    let third = bess_hil()
        .args([
            "run", "default", "--ticks", "2000", "--run-id", &ib, "--out", d,
        ])
        .output()
        .expect("third run");
    let err = text(&third.stderr);
    println!("third run: {}", err.trim());
    assert_eq!(third.status.code(), Some(2), "{err}");
    assert!(
        err.contains("holds an earlier run") && err.contains("run.mcap") && err.contains("--force"),
        "{err}"
    );
    assert_eq!(
        std::fs::read(dir.join("run.mcap")).ok().as_deref(),
        Some(&log[..]),
        "the first log changed"
    );
    // ... and replaces it only when told to.
    let forced = bess_hil()
        .args(["run", "default", "--mode", "lockstep", "--ticks", "2000"])
        .args(["--run-id", &ib, "--force", "--out", d])
        .output()
        .expect("forced run");
    assert_eq!(forced.status.code(), Some(0), "{}", text(&forced.stderr));
    assert_eq!(report(&dir)["ticks"], 2000);
    // Without --out every run gets a folder of its own, and out/latest the newest.
    let cwd = Scratch::new("ownout-default");
    std::fs::create_dir_all(&*cwd).expect("cwd");
    let mut ids = Vec::new();
    for _ in 0..2 {
        let o = bess_hil()
            .args(["run", "default", "--mode", "lockstep", "--ticks", "1000"])
            .current_dir(&*cwd)
            .output()
            .expect("run without --out");
        let err = text(&o.stderr);
        assert_eq!(o.status.code(), Some(0), "{err}");
        let id = err
            .lines()
            .find_map(|l| l.strip_prefix("run ")?.split(':').next())
            .expect("the run says its id")
            .to_string();
        assert!(err.contains(&format!("files in out/{id}")), "{err}");
        ids.push(id);
    }
    assert_ne!(ids[0], ids[1]);
    for id in &ids {
        assert!(cwd.join("out").join(id).join("run.mcap").exists(), "{id}");
    }
    let latest = std::fs::read_link(cwd.join("out/latest")).expect("out/latest");
    assert_eq!(latest, Path::new(&ids[1]));
    // `replay report` and `timing` without a file read the newest run's, and say so.
    for cmd in [&["replay", "report"][..], &["timing"][..]] {
        let o = bess_hil()
            .args(cmd)
            .current_dir(&*cwd)
            .output()
            .expect("offline");
        let err = text(&o.stderr);
        assert_eq!(o.status.code(), Some(0), "{cmd:?}: {err}");
        assert!(
            err.contains(&format!(
                "reading the newest run's, out/latest → {}",
                ids[1]
            )),
            "{cmd:?}: {err}"
        );
    }
    let o = bess_hil()
        .arg("timing")
        .current_dir(db_cwd(&cwd))
        .output()
        .expect("timing");
    let err = text(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("no log named, and no out/latest here"),
        "{err}"
    );
}

#[test]
fn a_sigkilled_launchers_files_are_reclaimed_and_a_live_run_keeps_all_of_its_own() {
    let _one = common::machine::alone();
    let pid = std::process::id();
    let (killed, live) = (format!("ownkill{pid}"), format!("ownlive{pid}"));
    let (dk, dl) = (Scratch::new("ownkill"), Scratch::new("ownlive"));
    // The live run first: a run's start reclaims dead runs itself (tested below).
    let l = start(
        &live,
        &["--ticks", "20000", "--out", dl.to_str().unwrap_or("")],
    );
    let mine = shm_files_of(&live);
    let k = start(
        &killed,
        &["--ticks", "30000", "--out", dk.to_str().unwrap_or("")],
    );
    k.kill();
    wait_gone(&killed);
    let left = shm_files_of(&killed);
    println!("a SIGKILLed launcher left {} files", left.len());
    assert!(
        !left.is_empty(),
        "nothing to reclaim: the test shows nothing"
    );
    // A dry run names the dead run's files and removes nothing.
    let dry = bess_hil()
        .args(["clean", "--dry-run"])
        .output()
        .expect("clean --dry-run");
    let said = text(&dry.stdout);
    assert_eq!(dry.status.code(), Some(0), "{}", text(&dry.stderr));
    assert!(
        said.contains(&format!("would remove run {killed}:")),
        "{said}"
    );
    assert!(
        said.contains(&format!("kept run {live}: owned by pid")),
        "{said}"
    );
    assert_eq!(shm_files_of(&killed).len(), left.len());
    let clean = bess_hil().arg("clean").output().expect("clean");
    let said = text(&clean.stdout);
    println!("{said}");
    assert!(said.contains(&format!("removed run {killed}:")), "{said}");
    assert!(
        shm_files_of(&killed).is_empty(),
        "{:?}",
        shm_files_of(&killed)
    );
    let lost: Vec<&String> = mine.iter().filter(|f| !Path::new(f).exists()).collect();
    assert!(lost.is_empty(), "clean removed the live run's {lost:?}");
    // A second killed launcher: the next run's start reclaims it.
    let again = format!("ownkill2{pid}");
    let dk2 = Scratch::new("ownkill2");
    let k2 = start(
        &again,
        &["--ticks", "30000", "--out", dk2.to_str().unwrap_or("")],
    );
    k2.kill();
    wait_gone(&again);
    assert!(!shm_files_of(&again).is_empty());
    let dn = Scratch::new("ownnext");
    let next = bess_hil()
        .args([
            "run", "default", "--mode", "lockstep", "--ticks", "500", "--out",
        ])
        .arg(&*dn)
        .output()
        .expect("next run");
    let err = text(&next.stderr);
    assert_eq!(next.status.code(), Some(0), "{err}");
    assert!(err.contains("reclaimed") && err.contains(&again), "{err}");
    assert!(
        shm_files_of(&again).is_empty(),
        "{:?}",
        shm_files_of(&again)
    );
    let lost: Vec<&String> = mine.iter().filter(|f| !Path::new(f).exists()).collect();
    assert!(
        lost.is_empty(),
        "the next run removed the live run's {lost:?}"
    );
    let out = l.finish();
    assert_complete_and_clean(&out, &dl, &live);
}

#[test]
fn a_sigkilled_live_observer_leaves_nothing_behind_once_the_run_ends() {
    let _one = common::machine::alone();
    let id = format!("ownobs{}", std::process::id());
    let dir = Scratch::new("ownobs");
    let run = start(
        &id,
        &["--ticks", "8000", "--out", dir.to_str().unwrap_or("")],
    );
    let mut live = Reaped(
        bess_hil()
            .args(["live", "--run-id", &id, "--addr", "127.0.0.1:0"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("bess-hil live"),
    );
    let t0 = Instant::now();
    while pids_of(&id, &["bess-live"]).is_empty() && t0.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(
        !pids_of(&id, &["bess-live"]).is_empty(),
        "the observer started"
    );
    std::thread::sleep(Duration::from_secs(1));
    for p in pids_of(&id, &["bess-live"]) {
        sigkill(p);
    }
    sigkill(live.0.id());
    let _ = live.0.wait();
    let out = run.finish();
    assert_complete_and_clean(&out, &dir, &id);
    assert!(pids_of(&id, &["bess-live"]).is_empty());
}

/// An empty folder inside `cwd` (no out/latest in it).
fn db_cwd(cwd: &Path) -> std::path::PathBuf {
    let d = cwd.join("empty");
    std::fs::create_dir_all(&d).expect("empty folder");
    d
}

/// The verdict block of a run's stderr: from its `verdict:` line on.
fn verdict_of(err: &str) -> String {
    err.find("verdict:")
        .map_or(String::new(), |i| err[i..].to_string())
}

#[test]
fn every_way_a_run_ends_has_a_verdict_line_with_its_files_and_exit_code() {
    let _one = common::machine::alone();
    let pid = std::process::id();
    // Pass.
    let d = Scratch::new("verdict-pass");
    let o = bess_hil()
        .args([
            "run", "default", "--mode", "lockstep", "--ticks", "1000", "--out",
        ])
        .arg(&*d)
        .output()
        .expect("run");
    let v = verdict_of(&text(&o.stderr));
    println!("{v}");
    assert_eq!(o.status.code(), Some(0), "{v}");
    assert!(v.starts_with("verdict: PASS — "), "{v}");
    assert!(v.contains("exit 0 (ok)"), "{v}");
    assert!(
        v.contains(&format!("files: {}/ run.mcap (", d.display())),
        "{v}"
    );
    assert!(v.contains("report.json"), "{v}");
    assert!(
        v.contains(&format!(
            "next:  {} replay plot {}",
            env!("CARGO_BIN_EXE_bess-hil"),
            d.join("run.mcap").display()
        )),
        "{v}"
    );
    // Fail: a timing gate no run can meet.
    let d = Scratch::new("verdict-fail");
    let o = bess_hil()
        .args([
            "run",
            "default",
            "--ticks",
            "1000",
            "--max-p99-lateness-us",
            "0",
            "--out",
        ])
        .arg(&*d)
        .output()
        .expect("run");
    let v = verdict_of(&text(&o.stderr));
    println!("{v}");
    assert_eq!(o.status.code(), Some(6), "{v}");
    assert!(
        v.starts_with("verdict: FAIL — ") && v.contains("p99"),
        "{v}"
    );
    assert!(
        v.contains("exit 6 (timing gate missed)") && v.contains("run.mcap ("),
        "{v}"
    );
    assert!(
        v.contains(&format!(
            "next:  {} replay report",
            env!("CARGO_BIN_EXE_bess-hil")
        )),
        "{v}"
    );
    // Partial: the recorder stalled past its queues (SIGSTOP for 2 s of a 1 kHz
    // run): the log has gaps, so the claims cover only part of the run.
    let id = format!("verdictpart{pid}");
    let d = Scratch::new("verdict-partial");
    let run = start(&id, &["--ticks", "6000", "--out", d.to_str().unwrap_or("")]);
    let recorder = *pids_of(&id, &["bess-recorder"])
        .first()
        .expect("the recorder runs");
    // SIGSTOP, then SIGCONT, to the recorder of the run this test started.
    bess_run::process::sys::signal(recorder, bess_run::process::sys::SIGSTOP);
    std::thread::sleep(Duration::from_secs(2));
    bess_run::process::sys::signal(recorder, bess_run::process::sys::SIGCONT);
    let o = run.finish();
    let v = verdict_of(&text(&o.stderr));
    println!("{v}");
    assert_eq!(o.status.code(), Some(7), "{v}");
    assert!(v.starts_with("verdict: PARTIAL — "), "{v}");
    assert!(
        v.contains("exit 7 (partial)") && v.contains("run.mcap ("),
        "{v}"
    );
    // Stopped: SIGINT, as Ctrl-C.
    let id = format!("verdictstop{pid}");
    let d = Scratch::new("verdict-stop");
    let run = start(
        &id,
        &["--ticks", "20000", "--out", d.to_str().unwrap_or("")],
    );
    std::thread::sleep(Duration::from_secs(1));
    // SIGINT to the launcher this test started.
    bess_run::process::sys::signal(run.pid(), bess_run::process::sys::SIGINT);
    let o = run.finish();
    let v = verdict_of(&text(&o.stderr));
    println!("{v}");
    assert_eq!(o.status.code(), Some(5), "{v}");
    assert!(
        v.starts_with("verdict: STOPPED — terminated by a signal"),
        "{v}"
    );
    assert!(
        v.contains("exit 5 (terminated)") && v.contains("run.mcap ("),
        "{v}"
    );
    assert!(shm_files_of(&id).is_empty());
    // A start failure: the first cause in at most three lines, and no report.
    let d = Scratch::new("verdict-start");
    let o = bess_hil()
        .args(["run", "default", "--agent-program", "4=false", "--out"])
        .arg(&*d)
        .output()
        .expect("run");
    let (out, err) = (text(&o.stdout), text(&o.stderr));
    let v = verdict_of(&err);
    println!("{v}");
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        v.starts_with("verdict: FAIL before the first tick: false (battery 4)"),
        "{v}"
    );
    assert!(v.lines().count() <= 3, "{v}");
    assert!(v.contains("exit 2 (error)"), "{v}");
    assert!(
        !out.contains("estimator"),
        "an empty report was printed: {out}"
    );
}

/// `bess-hil check FILE` run from `cwd`.
fn check_in(file: &Path, cwd: &Path) -> Output {
    bess_hil()
        .arg("check")
        .arg(file)
        .current_dir(cwd)
        .output()
        .expect("check")
}

#[test]
fn agent_programs_are_named_when_missing_and_found_next_to_their_scenario() {
    let _one = common::machine::shared();
    // A misspelt program: named, with where it was looked for; nothing starts.
    let d = Scratch::new("misspelt");
    let id = format!("misspelt{}", std::process::id());
    let o = bess_hil()
        .args([
            "run",
            "default",
            "--run-id",
            &id,
            "--agent-program",
            "2=pyhton3 x.py",
            "--out",
        ])
        .arg(&*d)
        .output()
        .expect("run");
    let err = text(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains(
            "battery 2's agent program `pyhton3` was not found on PATH (from --agent-program)"
        ),
        "{err}"
    );
    assert!(
        err.lines().filter(|l| !l.trim().is_empty()).count() <= 4,
        "{err}"
    );
    assert!(shm_files_of(&id).is_empty() && processes_of(&id).is_empty());
    // A scenario whose agent program and its argument are relative to its folder,
    // run from another folder.
    if !common::python_ready() {
        return;
    }
    let dir = Scratch::new("relagent");
    std::fs::create_dir_all(dir.join("agents")).expect("dir");
    let example = std::fs::canonicalize("agent/python/examples/no_cooperation.py")
        .expect("the example agent");
    std::fs::write(
        dir.join("agents/shim.py"),
        format!(
            "import runpy, sys\nsys.argv[0] = {0:?}\nrunpy.run_path({0:?}, run_name='__main__')\n",
            example.display().to_string()
        ),
    )
    .expect("shim");
    let scenario = common::scenario_path("default");
    let text_in = std::fs::read_to_string(&scenario).expect("default.toml");
    let with_agent = text_in.replacen(
        "id = 2\n",
        "id = 2\nagent = { program = \"python3\", args = [\"agents/shim.py\"] }\n",
        1,
    );
    assert_ne!(with_agent, text_in, "battery 2 found");
    std::fs::write(dir.join("relative.toml"), with_agent).expect("scenario");
    let elsewhere = Scratch::new("relagent-cwd");
    std::fs::create_dir_all(&*elsewhere).expect("cwd");
    let check = check_in(&dir.join("relative.toml"), &elsewhere);
    assert_eq!(check.status.code(), Some(0), "{}", text(&check.stderr));
    assert!(
        !text(&check.stderr).contains("warning"),
        "{}",
        text(&check.stderr)
    );
    let out = dir.join("out");
    let o = bess_hil()
        .args(["run"])
        .arg(dir.join("relative.toml"))
        .args(["--mode", "lockstep", "--ticks", "300", "--out"])
        .arg(&out)
        .current_dir(&*elsewhere)
        .output()
        .expect("run");
    let err = text(&o.stderr);
    // It ran all its ticks (a program that does not cooperate leaves the funnel:
    // exit 1 is the claims' verdict, not a start failure).
    assert!(matches!(o.status.code(), Some(0 | 1)), "{err}");
    assert!(!err.contains("before the first tick"), "{err}");
    let r = report(&out);
    assert_eq!(r["ticks"], 300, "{err}");
    assert_eq!(r["coverage"]["complete"], true, "{err}");
    assert_eq!(
        r["agents"][1]["process"], "python3 shim.py (battery 2)",
        "{}",
        r["agents"]
    );
    // Its CPU line names it too, not as bess-agent 2.
    let cpu = r["timing"]["cpu"].to_string();
    assert!(
        cpu.contains("\"python3 shim.py (battery 2)\"") && !cpu.contains("bess-agent 2"),
        "{cpu}"
    );
    // A missing program and a missing csv load: `check` names each by field.
    let broken = text_in.replacen(
        "id = 2\n",
        "id = 2\nagent = { program = \"agents/nope.py\" }\n",
        1,
    );
    std::fs::write(dir.join("missing.toml"), broken).expect("scenario");
    let check = check_in(&dir.join("missing.toml"), &elsewhere);
    let err = text(&check.stderr);
    assert_eq!(check.status.code(), Some(2), "{err}");
    assert!(
        err.contains("battery 2's agent program `agents/nope.py` was not found")
            && err.contains(&dir.join("agents/nope.py").display().to_string()),
        "{err}"
    );
    let csv = text_in.replacen(
        "load = [\n",
        "load = [\n  { kind = \"csv\", file = \"loads/nope.csv\", column = \"p\" },\n",
        1,
    );
    std::fs::write(dir.join("csv.toml"), csv).expect("scenario");
    let check = check_in(&dir.join("csv.toml"), &elsewhere);
    let err = text(&check.stderr);
    assert_eq!(check.status.code(), Some(2), "{err}");
    assert!(
        err.contains("loads/nope.csv") && err.contains("battery"),
        "{err}"
    );
}

#[test]
fn the_timeline_lists_planned_and_supervision_events_with_their_comebacks() {
    let _one = common::machine::shared();
    // fault-kill-restart: battery 2 killed at 0.5 h, restarted at 1.0 h (lockstep).
    let d = Scratch::new("timeline");
    let o = bess_hil()
        .args(["run", "fault-kill-restart", "--mode", "lockstep", "--out"])
        .arg(&*d)
        .output()
        .expect("run");
    assert_eq!(o.status.code(), Some(0), "{}", text(&o.stderr));
    let r = report(&d);
    let t = r["timeline"].as_array().cloned().unwrap_or_default();
    let v = common::load("fault-kill-restart");
    let (kill, restart) = (v.scenario.time.tick_of(0.5), v.scenario.time.tick_of(1.0));
    let entry = |action: &str| {
        t.iter()
            .find(|e| e["action"] == action)
            .unwrap_or_else(|| panic!("no {action} in {t:?}"))
            .clone()
    };
    assert_eq!(entry("kill")["tick"], kill);
    assert_eq!(entry("kill")["battery"], 2);
    assert_eq!(entry("kill")["source"], "scenario");
    assert_eq!(entry("kill")["rejoin_tick"], restart);
    assert_eq!(entry("restart")["tick"], restart);
    assert!(text(&o.stdout).contains(&format!(
        "kill battery 2  [planned]; back at tick {restart}"
    )));
    // case3: isolate and restore, from the in-process runner's JSON.
    let json = d.join("case3.json");
    let o = bess_hil()
        .args(["sim", "case3-plug-and-play", "--json"])
        .arg(&json)
        .output()
        .expect("sim");
    assert_eq!(o.status.code(), Some(0), "{}", text(&o.stderr));
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).expect("json")).expect("JSON");
    let v = common::load("case3-plug-and-play");
    let planned: Vec<(String, u64)> = v
        .scenario
        .events
        .iter()
        .map(|e| {
            (
                format!("{:?}", e.action).to_lowercase(),
                v.scenario.time.tick_of(e.at),
            )
        })
        .collect();
    let got: Vec<(String, u64)> = r["timeline"]
        .as_array()
        .cloned()
        .unwrap_or_default()
        .iter()
        .map(|e| {
            (
                e["action"].as_str().unwrap_or("").replace('_', ""),
                e["tick"].as_u64().unwrap_or(0),
            )
        })
        .collect();
    assert_eq!(got.len(), planned.len(), "{got:?} vs {planned:?}");
    for p in &planned {
        assert!(got.contains(p), "{p:?} missing from {got:?}");
    }
}
