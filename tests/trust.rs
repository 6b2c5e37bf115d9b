//! Results off the happy path, with the real binaries: an unplanned agent crash
//! (the run completes, the crash is in the report and the log), a chaos run of 20
//! SIGKILLs under `--restart on-failure`, a full disk (root: a 3 MB tmpfs), and
//! damaged logs (cut, flipped, random, empty) through every offline command.
//! Each case states what the run or the tool must say and which exit code.

mod common;

use common::procs::Launcher;
use common::{agent_pid, out_dir, pids_of, processes_of, shm_files_of, text, Scratch};
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn bess_hil(args: &[&str]) -> Output {
    common::bess_hil(args)
}

fn report(dir: &Path) -> serde_json::Value {
    let s = std::fs::read_to_string(dir.join("report.json")).expect("report.json");
    serde_json::from_str(&s).expect("valid JSON")
}

/// Starts `bess-hil run SCENARIO ARGS` in the background and waits for `agents`
/// agent processes.
fn start(run_id: &str, dir: &Path, scenario: &str, args: &[&str], agents: usize) -> Launcher {
    let child = Command::new(env!("CARGO_BIN_EXE_bess-hil"))
        .args(["run", scenario, "--run-id", run_id, "--out"])
        .arg(dir)
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn bess-hil run");
    let t0 = Instant::now();
    while pids_of(run_id, &["bess-agent"]).len() < agents && t0.elapsed() < Duration::from_secs(20)
    {
        std::thread::sleep(Duration::from_millis(50));
    }
    Launcher(Some(child))
}

/// SIGKILLs `pid`.
fn sigkill(pid: u32) {
    // SIGKILL to an agent process of a run this test started.
    bess_run::process::sys::signal(pid, bess_run::process::sys::SIGKILL);
}

fn assert_nothing_left(run_id: &str) {
    assert!(
        processes_of(run_id).is_empty(),
        "orphans: {:?}",
        processes_of(run_id)
    );
    assert!(
        shm_files_of(run_id).is_empty(),
        "{:?}",
        shm_files_of(run_id)
    );
}

/// Per undirected edge `[a, b]`, the worst true funnel ratio of each estimator.
fn edge_ratios(r: &serde_json::Value) -> Vec<([u64; 2], f64, f64)> {
    let est = r["estimators"].as_array().expect("estimators");
    let edges = |k: usize| est[k]["edges"].as_array().expect("edges").clone();
    edges(0)
        .iter()
        .zip(edges(1))
        .map(|(p, s)| {
            let e = [
                p["edge"][0].as_u64().unwrap_or(0),
                p["edge"][1].as_u64().unwrap_or(0),
            ];
            let ratio =
                |x: &serde_json::Value| x["funnel_ratio_max"].as_f64().unwrap_or(f64::INFINITY);
            (e, ratio(p), ratio(&s))
        })
        .collect()
}

#[test]
fn an_unplanned_agent_crash_is_a_departure_and_the_run_completes_with_its_report() {
    let (id, dir) = ("crash1", Scratch::new("crash1"));
    let launcher = start(id, &dir, "case4-12-bess", &["--ticks", "12000"], 12);
    std::thread::sleep(Duration::from_secs(5));
    let pid = agent_pid(id, 5).expect("agent 5 runs");
    sigkill(pid);
    let out = launcher.finish();
    let (stdout, stderr) = (text(&out.stdout), text(&out.stderr));
    // The run went on to its end; the exit code still says a process failed.
    assert_eq!(out.status.code(), Some(8), "{stderr}");
    assert!(
        stdout.contains(&format!("agent 5 (pid {pid}) crashed at tick")),
        "{stdout}"
    );
    let r = report(&dir);
    assert_eq!(r["coverage"]["complete"], true, "{}", r["coverage"]);
    assert_eq!(r["ticks"], 12000);
    let sup = &r["supervision"];
    assert_eq!(sup["policy"], "never");
    assert_eq!(sup["crashes"][0]["battery"], 5);
    assert_eq!(sup["crashes"][0]["how"], "signal 9");
    assert_eq!(sup["given_up"][0], 5);
    // The timeline has the crash, with its pid and how, and the give-up; no rejoin.
    let timeline = r["timeline"].as_array().cloned().unwrap_or_default();
    let crash = timeline
        .iter()
        .find(|e| e["action"] == "crashed")
        .unwrap_or_else(|| panic!("no crash in the timeline: {timeline:?}"));
    assert_eq!(crash["battery"], 5);
    assert_eq!(crash["pid"], pid);
    assert_eq!(crash["how"], "signal 9");
    assert_eq!(crash["source"], "supervisor");
    assert!(crash.get("rejoin_tick").is_none(), "{crash}");
    assert!(timeline
        .iter()
        .any(|e| e["action"] == "given_up" && e["battery"] == 5));
    assert!(stdout.contains("crashed battery 5 (pid"), "{stdout}");
    let without = sup["ticks_without_agent"][4].as_u64().unwrap_or(0);
    assert!(
        (3000..11000).contains(&without),
        "battery 5 without its agent for {without} ticks"
    );
    // Survivors keep their funnels (the departed battery's edges are down).
    common::assert_funnel_held_json(&r);
    assert!(r["failures"][0].as_str().unwrap_or("").contains("signal 9"));
    // As for `isolate`: the departed bus leaves the network with its load, so the
    // survivors still meet the demand on the bus (a killed-only battery would leave
    // its load unserved: several % of demand).
    let imbalance = r["supply_demand"]["relative_imbalance_before_knee"]
        .as_f64()
        .unwrap_or(1.0);
    assert!(imbalance < 0.01, "∫|ΣP−ΣD| = {imbalance} of demand");
    // The log holds the crash and the departure; its replay applies the same.
    let replay = bess_hil(&[
        "replay",
        "report",
        dir.join("run.mcap").to_str().unwrap_or(""),
    ]);
    assert_eq!(replay.status.code(), Some(0), "{}", text(&replay.stderr));
    assert!(
        text(&replay.stdout).contains("agent 5"),
        "{}",
        text(&replay.stdout)
    );
    // A log whose plant ticks stop before the crash covers fewer ticks, but the
    // crash it holds is still reported (it decides the run's verdict).
    let crash_tick = sup["crashes"][0]["tick"].as_u64().expect("crash tick");
    let files = [dir.join("run.mcap")];
    let (mut cut, _) = bess_hil::replay::load(&files).expect("the log");
    let ticks = bess_bus::Channel::PlantTick.topic();
    cut.messages.retain(|m| {
        m.topic != ticks
            || bess_bus::schema::decode::<bess_bus::PlantTickMsg>(&m.data, &m.topic)
                .is_ok_and(|t| t.header.tick + 10 < crash_tick)
    });
    let r = bess_hil::replay::report(&cut, &files).expect("replay of the cut log");
    assert!(
        !r.coverage.complete && r.coverage.ticks_covered + 10 <= crash_tick,
        "{:?}",
        r.coverage
    );
    let crashes = r.supervision.map(|s| s.crashes).unwrap_or_default();
    assert!(
        crashes
            .iter()
            .any(|c| c.battery == 5 && c.tick == crash_tick),
        "crash at tick {crash_tick} after the covered span: {crashes:?}"
    );
    assert_nothing_left(id);
}

/// A small deterministic generator for the chaos schedule (seeded, reproducible).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> u64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        self.0 >> 33
    }
}

#[test]
fn chaos_twenty_sigkills_under_on_failure_lose_nothing_and_keep_untouched_funnels() {
    // Case 4 (12 agents, 1 kHz) for 65 s; 20+ SIGKILLs from outside the plant at
    // seeded random times, of agents drawn from a subset, so the ring keeps edges
    // whose two ends are never killed.
    let (id, dir) = ("chaos", Scratch::new("chaos"));
    let victims = [4u32, 5, 6, 10, 11];
    let launcher = start(
        id,
        &dir,
        "case4-12-bess",
        &[
            "--ticks",
            "65000",
            "--restart",
            "on-failure",
            "--max-restarts",
            "20",
        ],
        12,
    );
    let t0 = Instant::now();
    let mut rng = Lcg(0x5eed);
    let mut kills: Vec<(u32, u32, f64)> = Vec::new();
    let mut last_kill = [Instant::now() - Duration::from_secs(9); 13];
    while kills.len() < 24 && t0.elapsed() < Duration::from_secs(58) {
        // The next kill 0.8–2.8 s later, of a random victim that is up again.
        std::thread::sleep(Duration::from_millis(800 + rng.next() % 2000));
        let battery = victims[(rng.next() % victims.len() as u64) as usize];
        if last_kill[battery as usize].elapsed() < Duration::from_millis(1500) {
            continue;
        }
        if let Some(pid) = agent_pid(id, battery) {
            sigkill(pid);
            kills.push((battery, pid, t0.elapsed().as_secs_f64()));
            last_kill[battery as usize] = Instant::now();
        }
    }
    let out = launcher.finish();
    let stderr = text(&out.stderr);
    assert!(kills.len() >= 20, "only {} kills delivered", kills.len());
    assert_eq!(out.status.code(), Some(8), "{stderr}");
    let r = report(&dir);
    assert_eq!(r["coverage"]["complete"], true, "{}", r["coverage"]);
    // Every kill is in the report, as a crash with its signal, and was respawned.
    let sup = &r["supervision"];
    let crashes = sup["crashes"].as_array().expect("crashes");
    for (battery, pid, _) in &kills {
        assert!(
            crashes
                .iter()
                .any(|c| c["pid"] == *pid && c["battery"] == *battery && c["how"] == "signal 9"),
            "kill of agent {battery} (pid {pid}) missing from the report"
        );
    }
    assert_eq!(crashes.len(), kills.len(), "{crashes:?}");
    let restarts = sup["restarts"].as_array().map_or(0, Vec::len);
    assert_eq!(restarts, kills.len(), "every killed agent rejoined");
    // Each crash in the timeline names the tick its battery's new agent rejoined.
    let timeline = r["timeline"].as_array().cloned().unwrap_or_default();
    let crashed: Vec<&serde_json::Value> = timeline
        .iter()
        .filter(|e| e["action"] == "crashed")
        .collect();
    assert_eq!(crashed.len(), kills.len(), "{timeline:?}");
    for c in crashed {
        let (tick, back) = (c["tick"].as_u64(), c["rejoin_tick"].as_u64());
        assert!(
            back.is_some_and(|b| tick.is_some_and(|t| b >= t)),
            "a crash without its rejoin: {c}"
        );
    }
    // ... and in the log: the launcher's crash notices and the plant's departures.
    let log = bess_recorder::Log::read_file(&dir.join("run.mcap")).expect("the log");
    let notices = log
        .messages
        .iter()
        .filter(|m| m.topic == "bess/supervision")
        .count();
    assert!(
        notices >= 3 * kills.len(),
        "{notices} supervision samples for {} kills",
        kills.len()
    );
    // The recorder lost no sample of any process (sequence gaps per sender).
    let rec = &r["recording"];
    assert_eq!(rec["lost"], 0, "{}", rec["channels"]);
    // Edges whose two ends were never killed stay inside their funnels.
    let untouched: Vec<_> = edge_ratios(&r)
        .into_iter()
        .filter(|(e, _, _)| !victims.iter().any(|v| e.contains(&u64::from(*v))))
        .collect();
    assert!(untouched.len() >= 4, "{untouched:?}");
    for (e, p, s) in &untouched {
        assert!(*p < 1.0 && *s < 1.0, "edge {e:?}: power {p}, soc {s}");
    }
    let est = r["estimators"].as_array().expect("estimators");
    println!(
        "chaos: {} SIGKILLs in {:.0} s ({:?}), {} crashes and {} restarts in the report, {} supervision samples in the log; \
         recorder lost {} of {} messages; funnel restarts {} (power) / {} (soc); \
         untouched edges max ratio power {:.3}, soc {:.3}; all edges max power {:.3}, soc {:.3}; ticks without agent {}",
        kills.len(),
        kills.last().map_or(0.0, |k| k.2),
        kills.iter().map(|k| k.0).collect::<Vec<_>>(),
        crashes.len(),
        restarts,
        notices,
        rec["lost"],
        rec["messages"],
        est[0]["guard"]["funnel_restarts"],
        est[1]["guard"]["funnel_restarts"],
        untouched.iter().map(|u| u.1).fold(0.0, f64::max),
        untouched.iter().map(|u| u.2).fold(0.0, f64::max),
        est[0]["funnel_ratio_max"],
        est[1]["funnel_ratio_max"],
        sup["ticks_without_agent"],
    );
    assert_nothing_left(id);
}

/// A tmpfs of `size` mounted on a directory this test made; unmounted and removed
/// when dropped, also when the test fails.
struct SmallDisk(std::path::PathBuf);
impl SmallDisk {
    fn mount(tag: &str, size: &str) -> SmallDisk {
        let dir = out_dir(tag);
        std::fs::create_dir_all(&dir).expect("mount point");
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(&dir)
            .status()
            .is_ok_and(|s| s.success());
        if !ok {
            let _ = std::fs::remove_dir(&dir);
            panic!(
                "mount -t tmpfs on {} failed (the test runs as root)",
                dir.display()
            );
        }
        SmallDisk(dir)
    }
}
impl Drop for SmallDisk {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.0).status();
        let _ = std::fs::remove_dir(&self.0);
    }
}

#[test]
fn a_full_disk_stops_the_run_and_keeps_a_readable_partial_log() {
    // geteuid has no preconditions.
    if !bess_run::process::sys::is_root() {
        eprintln!("skipped: mounting a small tmpfs needs root (CI runs as root)");
        return;
    }
    let disk = SmallDisk::mount("enospc", "3m");
    let id = "enospc";
    // Asked to, the launcher refuses up front: the estimate exceeds the free space.
    let refused = bess_hil(&[
        "run",
        "default",
        "--run-id",
        id,
        "--require-space",
        "--out",
        disk.0.to_str().unwrap_or(""),
    ]);
    assert_eq!(refused.status.code(), Some(2), "{}", text(&refused.stderr));
    assert!(
        text(&refused.stderr).contains("refusing (--require-space)"),
        "{}",
        text(&refused.stderr)
    );
    assert!(
        !disk.0.join("run.mcap").exists(),
        "a refused run starts nothing"
    );
    let out = Command::new(env!("CARGO_BIN_EXE_bess-hil"))
        .args(["run", "default", "--run-id", id, "--out"])
        .arg(&disk.0)
        .output()
        .expect("run");
    let (stdout, stderr) = (text(&out.stdout), text(&out.stderr));
    // The recorder's death stopped the run at once, with a clear message ...
    assert_eq!(out.status.code(), Some(8), "{stderr}");
    assert!(stderr.contains("bess-recorder died"), "{stderr}");
    assert!(
        stderr.contains("estimated") || stderr.contains("needs about"),
        "no space warning: {stderr}"
    );
    // ... and the report of what happened up to then is printed (the disk is full).
    assert!(
        stdout.contains("PARTIAL: claims cover ticks 0–"),
        "{stdout}"
    );
    assert!(!stdout.contains("FUNNEL LEFT"), "{stdout}");
    // ... saying when recording stopped.
    assert!(
        stdout.contains("(recording stopped after tick "),
        "{stdout}"
    );
    // The partial log is readable over what it holds, and `recover` completes it.
    let log = disk.0.join("run.mcap");
    let replay = bess_hil(&["replay", "report", log.to_str().unwrap_or("")]);
    assert_eq!(replay.status.code(), Some(7), "{}", text(&replay.stderr));
    assert!(
        !text(&replay.stdout).contains("FUNNEL LEFT"),
        "{}",
        text(&replay.stdout)
    );
    let scratch = Scratch::new("enospc-fixed");
    std::fs::create_dir_all(&*scratch).expect("scratch");
    let fixed = scratch.join("fixed.mcap");
    let rec = bess_hil(&[
        "recover",
        log.to_str().unwrap_or(""),
        fixed.to_str().unwrap_or(""),
    ]);
    assert!(rec.status.success(), "{}", text(&rec.stderr));
    let again = bess_recorder::Log::read_file(&fixed).expect("recovered");
    assert!(again.complete && !again.messages.is_empty());
    assert_nothing_left(id);
}

/// How a copy of a good log is damaged, and what every offline command must say.
struct Damage {
    name: &'static str,
    damage: fn(&[u8]) -> Vec<u8>,
    /// Exit code of `replay report`, and a text its output must hold.
    report_code: i32,
    says: &'static str,
}

fn flip_200(b: &[u8]) -> Vec<u8> {
    let mut v = b.to_vec();
    let mut rng = Lcg(7);
    for _ in 0..200 {
        let i = (v.len() / 4) + (rng.next() as usize % (v.len() / 2));
        v[i] ^= 0xA5;
    }
    v
}

const DAMAGES: [Damage; 4] = [
    Damage {
        name: "cut at 37 %",
        damage: |b| b[..b.len() * 37 / 100].to_vec(),
        report_code: 7,
        says: "PARTIAL: claims cover ticks 0–",
    },
    Damage {
        name: "200 bytes flipped",
        damage: flip_200,
        report_code: 2,
        says: "chunk fails its integrity check",
    },
    Damage {
        name: "random bytes",
        damage: |_| {
            let mut rng = Lcg(3);
            (0..4096).map(|_| rng.next() as u8).collect()
        },
        report_code: 2,
        says: "not an MCAP file",
    },
    Damage {
        name: "empty",
        damage: |_| Vec::new(),
        report_code: 2,
        says: "not an MCAP file (the file is empty)",
    },
];

#[test]
fn damaged_logs_are_replayed_over_what_they_hold_or_refused_clearly() {
    let dir = Scratch::new("damage");
    let run = bess_hil(&[
        "run",
        "default",
        "--mode",
        "lockstep",
        "--run-id",
        "damage",
        "--out",
        dir.to_str().unwrap_or(""),
    ]);
    assert!(run.status.success(), "{}", text(&run.stderr));
    let good = std::fs::read(dir.join("run.mcap")).expect("run.mcap");
    for d in &DAMAGES {
        let file = dir.join(format!("{}.mcap", d.name.replace([' ', '%'], "_")));
        std::fs::write(&file, (d.damage)(&good)).expect("write damaged copy");
        let f = file.to_str().unwrap_or("");
        let out = bess_hil(&["replay", "report", f]);
        let all = format!("{}{}", text(&out.stdout), text(&out.stderr));
        assert_eq!(out.status.code(), Some(d.report_code), "{}: {all}", d.name);
        assert!(all.contains(d.says), "{}: {all}", d.name);
        // Never a violation the recorded data does not show.
        assert!(!all.contains("FUNNEL LEFT"), "{}: {all}", d.name);
        if d.report_code == 2 {
            assert!(
                all.contains(f),
                "{}: the error names the file: {all}",
                d.name
            );
            // Every offline command refuses it the same way, export included.
            for cmd in [
                vec!["replay", "verify", f],
                vec!["timing", f],
                vec![
                    "replay",
                    "export",
                    f,
                    "--csv",
                    dir.join("csv").to_str().unwrap_or(""),
                ],
            ] {
                let o = bess_hil(&cmd);
                assert_eq!(o.status.code(), Some(2), "{} {cmd:?}", d.name);
                assert!(
                    text(&o.stderr).contains(d.says),
                    "{} {cmd:?}: {}",
                    d.name,
                    text(&o.stderr)
                );
            }
        }
    }
    // The cut log: the span is exactly what it holds.
    let cut = bess_hil(&[
        "replay",
        "report",
        dir.join("cut_at_37__.mcap").to_str().unwrap_or(""),
        "--json",
        dir.join("cut.json").to_str().unwrap_or(""),
    ]);
    assert_eq!(cut.status.code(), Some(7));
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("cut.json")).expect("json"))
            .expect("parse");
    let covered = r["coverage"]["ticks_covered"].as_u64().unwrap_or(0);
    assert_eq!(r["coverage"]["ticks_planned"], 20000);
    assert_eq!(r["ticks"].as_u64(), Some(covered));
    assert!(
        (5000..9000).contains(&covered),
        "{covered} ticks covered of a 37 % cut"
    );
    // `timing` of the cut log says it is partial, and over what.
    let timing = bess_hil(&[
        "timing",
        dir.join("cut_at_37__.mcap").to_str().unwrap_or(""),
    ]);
    let said = text(&timing.stdout);
    assert_eq!(
        timing.status.code(),
        Some(7),
        "{said}{}",
        text(&timing.stderr)
    );
    assert!(
        said.contains("PARTIAL: the log ends early") && said.contains("of 20000 planned"),
        "{said}"
    );
    // One edge message taken out of the middle (a sample the recorder lost): only
    // its sender's sequence gap shows it, and the claims stop before it.
    let mut log = bess_recorder::Log::read(&good).expect("good log");
    let at = log
        .messages
        .iter()
        .enumerate()
        .filter(|(_, m)| m.topic == "bess/edge/2")
        .nth(100)
        .map(|(i, _)| i)
        .expect("edge messages");
    log.messages.remove(at);
    let gapped = dir.join("gapped.mcap");
    log.write_to(&gapped).expect("write");
    let g = bess_hil(&["replay", "report", gapped.to_str().unwrap_or("")]);
    let said = text(&g.stdout);
    assert_eq!(g.status.code(), Some(7), "{said}");
    assert!(
        said.contains("gap on bess/edge/2 (sender 2): 1 samples missing after tick"),
        "{said}"
    );
    // The flipped log: refused, or with --skip-corrupt replayed as partial, and
    // `recover` salvages every intact chunk.
    let flipped = dir.join("200_bytes_flipped.mcap");
    let f = flipped.to_str().unwrap_or("");
    let skip = bess_hil(&["replay", "report", f, "--skip-corrupt"]);
    assert_eq!(skip.status.code(), Some(7), "{}", text(&skip.stderr));
    assert!(text(&skip.stderr).contains("dropped corrupt chunk at byte"));
    let fixed = dir.join("fixed.mcap");
    let rec = bess_hil(&["recover", f, fixed.to_str().unwrap_or("")]);
    assert!(rec.status.success(), "{}", text(&rec.stderr));
    assert!(
        text(&rec.stdout).contains("corrupt chunks or records dropped"),
        "{}",
        text(&rec.stdout)
    );
    let again = bess_hil(&["replay", "report", fixed.to_str().unwrap_or("")]);
    assert_eq!(
        again.status.code(),
        Some(7),
        "the salvaged log has gaps: {}",
        text(&again.stdout)
    );
}

#[test]
fn a_log_of_a_scenario_with_csv_loads_replays_without_the_csv_file() {
    let dir = Scratch::new("csvlog");
    std::fs::create_dir_all(&*dir).expect("dir");
    let base = std::fs::read_to_string(common::scenario_path("default")).expect("default");
    // Battery 1's constant term becomes a CSV series next to the scenario file.
    let changed = base.replacen(
        "{ kind = \"constant\", value = 0.1 },",
        "{ kind = \"csv\", file = \"load1.csv\", column = \"kw\" },",
        1,
    );
    assert_ne!(changed, base, "the default scenario changed shape");
    let (scenario, csv) = (dir.join("csv.toml"), dir.join("load1.csv"));
    std::fs::write(&scenario, changed).expect("scenario");
    std::fs::write(&csv, "time,kw\n0,0.1\n1,0.11\n2,0.1\n3,0.09\n").expect("csv");
    let out = dir.join("out");
    let run = bess_hil(&[
        "run",
        scenario.to_str().unwrap_or(""),
        "--mode",
        "lockstep",
        "--run-id",
        "csvlog",
        "--out",
        out.to_str().unwrap_or(""),
        "--json",
        dir.join("live.json").to_str().unwrap_or(""),
    ]);
    assert!(run.status.success(), "{}", text(&run.stderr));
    // The log is self-contained: the CSV file is gone, the replay still equals the run.
    std::fs::remove_file(&csv).expect("remove csv");
    let log = bess_recorder::Log::read_file(&out.join("run.mcap")).expect("log");
    assert!(
        log.attachments.contains_key("load/load1.csv"),
        "{:?}",
        log.attachments.keys()
    );
    let replay = bess_hil(&[
        "replay",
        "report",
        out.join("run.mcap").to_str().unwrap_or(""),
        "--json",
        dir.join("replayed.json").to_str().unwrap_or(""),
    ]);
    assert!(replay.status.success(), "{}", text(&replay.stderr));
    let read = |f: &str| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(dir.join(f)).expect("json")).expect("parse")
    };
    let (live, replayed) = (read("live.json"), read("replayed.json"));
    assert_eq!(live["estimators"], replayed["estimators"]);
    assert_eq!(live["supply_demand"], replayed["supply_demand"]);
}

#[test]
fn with_on_recorder_failure_continue_the_run_completes_and_says_the_record_stopped() {
    let (id, dir) = ("recgo", Scratch::new("recgo"));
    let launcher = start(
        id,
        &dir,
        "default",
        &["--ticks", "6000", "--on-recorder-failure", "continue"],
        4,
    );
    std::thread::sleep(Duration::from_secs(2));
    let pid = *pids_of(id, &["bess-recorder"])
        .first()
        .expect("the recorder runs");
    sigkill(pid);
    let out = launcher.finish();
    let (stdout, stderr) = (text(&out.stdout), text(&out.stderr));
    assert_eq!(out.status.code(), Some(8), "{stderr}");
    assert!(stderr.contains("bess-recorder died (signal 9)"), "{stderr}");
    let r = report(&dir);
    // The plant played every tick, but the claims are measured on the log, which
    // stops where the recorder died: the report covers that much and says so.
    assert_eq!(r["coverage"]["complete"], false, "{}", r["coverage"]);
    assert_eq!(r["coverage"]["ticks_planned"], 6000);
    let covered = r["coverage"]["ticks_covered"].as_u64().unwrap_or(u64::MAX);
    assert!(covered > 0 && covered < 6000, "{}", r["coverage"]);
    // The plant's own timing still covers every tick.
    assert_eq!(r["timing"]["ticks"], 6000, "{}", r["timing"]);
    let reason = r["coverage"]["reason"].as_str().unwrap_or("");
    assert!(
        reason.starts_with("recording stopped after tick"),
        "{reason}"
    );
    assert!(
        r["failures"][0]
            .as_str()
            .unwrap_or("")
            .contains("bess-recorder died"),
        "{}",
        r["failures"]
    );
    assert!(stdout.contains("FAILED: bess-recorder died"), "{stdout}");
    assert_nothing_left(id);
}

#[test]
fn a_stalled_recorder_slows_a_lockstep_run_but_loses_nothing() {
    // Lockstep runs at ≈ 10 k ticks/s here; a 1 s stop of the recorder is ten times
    // what its queues hold at that speed. The plant waits for it instead.
    let (id, dir) = ("stall", Scratch::new("stall"));
    let launcher = start(id, &dir, "case1-event", &["--mode", "lockstep"], 4);
    std::thread::sleep(Duration::from_secs(2));
    let rec = *pids_of(id, &["bess-recorder"])
        .first()
        .expect("the recorder runs");
    // SIGSTOP/SIGCONT to the recorder of a run this test started.
    bess_run::process::sys::signal(rec, bess_run::process::sys::SIGSTOP);
    std::thread::sleep(Duration::from_secs(1));
    bess_run::process::sys::signal(rec, bess_run::process::sys::SIGCONT);
    let out = launcher.finish();
    assert!(out.status.success(), "{}", text(&out.stderr));
    let r = report(&dir);
    let rec = &r["recording"];
    assert_eq!(rec["lost"], 0, "{}", rec["channels"]);
    assert!(
        rec["lag_max_us"].as_f64().unwrap_or(0.0) > 500_000.0,
        "the stall happened: {}",
        rec["lag_max_us"]
    );
    let replay = bess_hil(&[
        "replay",
        "report",
        dir.join("run.mcap").to_str().unwrap_or(""),
    ]);
    assert_eq!(replay.status.code(), Some(0), "{}", text(&replay.stdout));
    assert_nothing_left(id);
}
