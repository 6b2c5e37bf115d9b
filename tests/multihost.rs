//! Runs across hosts, on hosts simulated on this machine (root only): network
//! namespaces joined by veth pairs, each with private `/dev/shm` and
//! `/tmp/iceoryx2` ([`common::hosts`]), a `bess-bridge` on each carrying the
//! run's samples over zenoh on their veth.

mod common;

use common::hosts::Hosts;
use common::procs::{address_after, spawn_lines, wait_exit};
use common::Scratch;
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::path::Path;
use std::time::Duration;

fn is_root() -> bool {
    bess_bus::process::sys::is_root()
}

/// Realtime runs on two cores, two bridges each: one test at a time, so that each
/// judges the link and not its neighbour test.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// The start of a test that builds hosts: one at a time, as root (else it says it
/// is skipped and gives `None`), with every binary it spawns built.
fn hosts_test() -> Option<std::sync::MutexGuard<'static, ()>> {
    let one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    if !is_root() {
        eprintln!("skipped: network namespaces need root (CI runs as root)");
        return None;
    }
    common::ensure_bridge_built();
    Some(one)
}

/// A realtime run on host B: host A sees none of its iceoryx2 services (attaching
/// by its id is refused there, as it is not on B), nor does the machine itself;
/// A reaches B's live dashboard over their veth, the machine cannot; everything
/// the harness made is gone afterwards.
#[test]
fn namespaced_hosts_share_no_services_and_reach_each_other_only_over_their_link() {
    let Some(_one) = hosts_test() else {
        return;
    };
    let bin = env!("CARGO_BIN_EXE_bess-hil");
    let out = Scratch::new("multihost-isolation");
    let run_id = format!("mhiso{}", std::process::id());
    let (holders, made) = {
        let hosts = Hosts::new("bmh", 2);
        let (_, b_addr) = Hosts::link(1);
        let (mut run, lines) = spawn_lines(
            hosts
                .command(1, bin)
                .args(["run", "default", "--ticks", "8000", "--run-id", &run_id])
                .args(["--live", &format!("{b_addr}:0")])
                .arg("--out")
                .arg(&*out),
        );
        let ws = address_after(&lines, "ws://");
        let dashboard: SocketAddr = address_after(&lines, "http://")
            .parse()
            .expect("dashboard address");
        assert_eq!(dashboard.ip(), b_addr, "bound where it was asked to");

        // On host A there is no such run: no card, no live process.
        for args in [
            vec!["live", "--run-id", &run_id],
            vec!["live", "--run-id", &run_id, "--scenario", "default"],
        ] {
            let a = hosts.command(0, bin).args(&args).output().expect("runs");
            let err = String::from_utf8_lossy(&a.stderr);
            assert_eq!(a.status.code(), Some(2), "host A, {args:?}: {err}");
            assert!(err.contains("no run"), "{err}");
        }
        // On B the same attaches: A's refusal is the isolation, not the id.
        let (mut second, second_lines) = spawn_lines(hosts.command(1, bin).args([
            "live",
            "--run-id",
            &run_id,
            "--addr",
            "127.0.0.1:0",
        ]));
        address_after(&second_lines, "ws://");
        // Nor does the machine itself see the run's files.
        assert!(common::shm_files_of(&run_id).is_empty());
        assert!(!bess_bus::scenario_card(&run_id).exists());

        // A reaches B's dashboard over the veth; the machine has no route there.
        let script = format!(
            "exec 3<>/dev/tcp/{}/{} && printf 'GET /config.json HTTP/1.0\\r\\n\\r\\n' >&3 && cat <&3",
            dashboard.ip(),
            dashboard.port()
        );
        let got = hosts
            .command(0, "/bin/bash")
            .args(["-c", &script])
            .output()
            .expect("bash on host A");
        let body = String::from_utf8_lossy(&got.stdout);
        let port = ws.rsplit(':').next().expect("port");
        assert!(
            body.contains("200 OK") && body.contains(&format!("\"ws_port\":{port}")),
            "host A got: {body}"
        );
        let from_machine = TcpStream::connect_timeout(&dashboard, Duration::from_millis(500));
        if let Ok(mut s) = from_machine {
            // Connected: then nothing may answer (it would be another host's).
            let _ = s.write_all(b"GET /config.json HTTP/1.0\r\n\r\n");
            let mut text = String::new();
            let _ = s.read_to_string(&mut text);
            assert!(!text.contains("ws_port"), "the machine reached host B");
        }

        let status = wait_exit(&mut run, Duration::from_secs(90));
        assert!(status.success(), "the run on host B: {status}");
        assert!(wait_exit(&mut second, Duration::from_secs(30)).success());
        let report = std::fs::read_to_string(out.join("report.json")).expect("report");
        let report: serde_json::Value = serde_json::from_str(&report).expect("JSON");
        assert_eq!(report["ticks"], 8000);
        let holders = [hosts.holder(0), hosts.holder(1)];
        let made = Hosts::existing("bmh");
        (holders, made)
    };
    // Dropped: every namespace and holder made is gone.
    assert_eq!(made.len(), 2, "{made:?}");
    assert!(
        Hosts::existing("bmh").is_empty(),
        "{:?}",
        Hosts::existing("bmh")
    );
    for pid in holders {
        assert!(
            !Path::new(&format!("/proc/{pid}")).exists()
                || std::fs::read_to_string(format!("/proc/{pid}/stat"))
                    .is_ok_and(|s| s.contains(") Z ")),
            "holder {pid} still runs"
        );
    }
}

/// The hosts file the tests use: `default` split over the harness's first link
/// (plant, 1 and 2 on host a = 10.213.1.1; 3 and 4 on host b = 10.213.1.2).
fn two_hosts_file() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("config/hosts/default-two-hosts.toml")
}

/// Lockstep `default` with batteries 3 and 4 on another host: every setpoint and
/// the report bit-identical to `sim`, the log complete with nothing lost, and
/// nothing left on either host or the machine.
#[test]
fn lockstep_across_two_hosts_is_bit_identical_to_sim() {
    let Some(_one) = hosts_test() else {
        return;
    };
    let bin = env!("CARGO_BIN_EXE_bess-hil");
    let file = two_hosts_file();
    let out = Scratch::new("multihost-lockstep");
    let run_id = format!("mhlock{}", std::process::id());
    let hosts = Hosts::new("bml", 2);
    // Host b first: its bridge and agents wait for the plant.
    let (mut b, b_lines) = spawn_lines(
        hosts
            .command(1, bin)
            .args(["host", "b", "--hosts"])
            .arg(&file)
            .args(["--scenario", "default", "--run-id", &run_id])
            .args(["--mode", "lockstep"]),
    );
    address_after(&b_lines, "ready on tcp/");
    let t0 = std::time::Instant::now();
    let a = hosts
        .command(0, bin)
        .args(["run", "default", "--mode", "lockstep", "--hosts"])
        .arg(&file)
        .args(["--run-id", &run_id, "--out"])
        .arg(&*out)
        .output()
        .expect("bess-hil run on host a");
    let wall = t0.elapsed();
    let said = format!(
        "{}{}",
        String::from_utf8_lossy(&a.stdout),
        String::from_utf8_lossy(&a.stderr)
    );
    assert!(a.status.success(), "the run on host a:\n{said}");
    let b_status = wait_exit(&mut b, Duration::from_secs(30));
    assert!(b_status.success(), "host b: {b_status}");

    let v = common::load("default");
    let mut sim = bess_hil::Sim::new(&v);
    sim.setpoint_log = Some(Vec::new());
    while !sim.done() {
        sim.step();
    }
    let expected = common::setpoint_log_of(&mut sim);
    let (log, files) = bess_hil::replay::load(&[out.join("run.mcap")]).expect("a readable log");
    let got = common::logged_setpoints(&log);
    assert_eq!(got.len(), 4 * 20_000);
    common::assert_setpoints_identical(&got, &expected);
    let mut sim_r = serde_json::to_value(sim.report()).expect("json");
    sim_r["scenario"] = serde_json::json!("default");
    let strip = |mut r: serde_json::Value| {
        if let Some(o) = r.as_object_mut() {
            for k in ["timing", "agents", "recording", "schedulability"] {
                o.remove(k);
            }
        }
        r
    };
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).expect("report"))
            .expect("JSON");
    assert_eq!(strip(report.clone()), sim_r, "the run's report vs sim's");
    let replayed = bess_hil::replay::report(&log, &files).expect("replay");
    assert_eq!(
        strip(serde_json::to_value(&replayed).expect("json")),
        sim_r,
        "replayed from the log"
    );
    assert!(log.complete);
    assert_eq!(report["recording"]["lost"], 0, "{}", report["recording"]);
    // replay verify: every step of every agent, wherever it ran, re-executed from
    // the log bit for bit.
    let verified = bess_hil::replay::verify::verify(&log).expect("verify");
    assert_eq!(verified.divergence, None);
    assert_eq!(verified.unverifiable, 0);
    assert!(verified.identical >= 4 * 20_000, "{verified:?}");
    // Every edge message of the remote agents is in the log: the same count as sim's.
    let edges_logged = log
        .messages
        .iter()
        .filter(|m| m.topic.starts_with("bess/edge/"))
        .count();
    let sim_messages: u64 = sim_r["estimators"]
        .as_array()
        .expect("estimators")
        .iter()
        .flat_map(|e| e["events"].as_array().cloned().unwrap_or_default())
        .map(|d| d["messages_on_wire"].as_u64().unwrap_or(0))
        .sum();
    assert_eq!(
        edges_logged as u64, sim_messages,
        "edge messages logged vs sim's"
    );
    println!(
        "lockstep across 2 hosts: {} ticks in {:.2} s ({:.0} ticks/s), setpoints and report bit-identical to sim, replay verify {} steps identical, {edges_logged} edge messages, 0 lost",
        20_000,
        wall.as_secs_f64(),
        20_000.0 / wall.as_secs_f64(),
        verified.identical
    );
    drop(hosts);
    assert!(Hosts::existing("bml").is_empty());
    assert!(common::shm_files_of(&run_id).is_empty());
}

/// Lockstep `default` over three hosts — the plant alone on a, {1, 3} on b,
/// {2, 4} on c — so every edge message crosses b ⇄ c through a's bridge: every
/// setpoint bit-identical to `sim`, nothing lost.
#[test]
fn lockstep_across_three_hosts_relays_every_edge_bit_identically() {
    let Some(_one) = hosts_test() else {
        return;
    };
    let bin = env!("CARGO_BIN_EXE_bess-hil");
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/hosts/default-three-hosts.toml");
    let out = Scratch::new("multihost-three");
    let run_id = format!("mh3{}", std::process::id());
    let hosts = Hosts::new("bm3", 3);
    let mut others = Vec::new();
    for (i, name) in [(1, "b"), (2, "c")] {
        let (p, lines) = spawn_lines(
            hosts
                .command(i, bin)
                .args(["host", name, "--hosts"])
                .arg(&file)
                .args(["--scenario", "default", "--run-id", &run_id])
                .args(["--mode", "lockstep"]),
        );
        address_after(&lines, "ready on tcp/");
        others.push(p);
    }
    let a = hosts
        .command(0, bin)
        .args(["run", "default", "--mode", "lockstep", "--hosts"])
        .arg(&file)
        .args(["--ticks", "5000", "--run-id", &run_id, "--out"])
        .arg(&*out)
        .output()
        .expect("bess-hil run on host a");
    assert!(
        a.status.success(),
        "{}{}",
        String::from_utf8_lossy(&a.stdout),
        String::from_utf8_lossy(&a.stderr)
    );
    for p in &mut others {
        assert!(wait_exit(p, Duration::from_secs(30)).success());
    }
    let v = common::load("default");
    let mut sim = bess_hil::Sim::new(&v);
    sim.setpoint_log = Some(Vec::new());
    for _ in 0..5000 {
        sim.step();
    }
    let expected = common::setpoint_log_of(&mut sim);
    let (log, _) = bess_hil::replay::load(&[out.join("run.mcap")]).expect("a readable log");
    let got = common::logged_setpoints(&log);
    assert_eq!(got.len(), 4 * 5000);
    common::assert_setpoints_identical(&got, &expected);
    let report = json(&out.join("report.json"));
    assert_eq!(report["recording"]["lost"], 0);
    let relayed = String::from_utf8_lossy(&a.stdout)
        .lines()
        .find(|l| l.contains("bess-bridge: host a:"))
        .map(str::to_string)
        .unwrap_or_default();
    assert!(
        !relayed.contains("relayed 0,"),
        "a relayed b ⇄ c: {relayed}"
    );
    println!("three hosts, lockstep, 5000 ticks bit-identical to sim; {relayed}");
    drop(hosts);
    assert!(common::shm_files_of(&run_id).is_empty());
}

/// Starts host b of `default` (`mode`) and waits until its bridge is ready.
fn start_host_b(
    hosts: &Hosts,
    run_id: &str,
    mode: &str,
) -> (common::procs::Reaped, std::sync::mpsc::Receiver<String>) {
    let (b, lines) = spawn_lines(
        hosts
            .command(1, env!("CARGO_BIN_EXE_bess-hil"))
            .args(["host", "b", "--hosts"])
            .arg(two_hosts_file())
            .args(["--scenario", "default", "--run-id", run_id, "--mode", mode]),
    );
    address_after(&lines, "ready on tcp/");
    (b, lines)
}

/// `bess-hil run default --hosts … --ticks N` (realtime) on host a, with its
/// output.
fn run_on_a(hosts: &Hosts, run_id: &str, ticks: &str, out: &Path) -> std::process::Output {
    hosts
        .command(0, env!("CARGO_BIN_EXE_bess-hil"))
        .args(["run", "default", "--hosts"])
        .arg(two_hosts_file())
        .args(["--ticks", ticks, "--run-id", run_id, "--out"])
        .arg(out)
        .output()
        .expect("bess-hil run on host a")
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).expect("readable")).expect("JSON")
}

/// Realtime 1 kHz `default` with batteries 3 and 4 on host b: the run completes,
/// every funnel holds, nothing is lost, and the schedulability report gives the
/// chain latency and the late setpoints per host.
#[test]
fn realtime_across_two_hosts_holds_the_funnels_and_reports_each_host() {
    let Some(_one) = hosts_test() else {
        return;
    };
    let out = Scratch::new("multihost-realtime");
    let run_id = format!("mhrt{}", std::process::id());
    let hosts = Hosts::new("bmr", 2);
    let (mut b, _) = start_host_b(&hosts, &run_id, "realtime");
    let a = run_on_a(&hosts, &run_id, "10000", &out);
    let said = String::from_utf8_lossy(&a.stdout).into_owned();
    assert!(
        a.status.success(),
        "{said}{}",
        String::from_utf8_lossy(&a.stderr)
    );
    assert!(wait_exit(&mut b, Duration::from_secs(30)).success());
    let report = json(&out.join("report.json"));
    assert_eq!(report["ticks"], 10_000);
    for e in report["estimators"].as_array().expect("estimators") {
        assert!(
            e["funnel_ratio_max"].as_f64() < Some(1.0),
            "{}",
            e["estimator"]
        );
    }
    assert_eq!(report["recording"]["lost"], 0);
    let per_host = report["schedulability"]["chain_per_host"]
        .as_array()
        .expect("chain latency per host");
    let names: Vec<&str> = per_host.iter().filter_map(|h| h["host"].as_str()).collect();
    assert_eq!(names, ["a", "b"]);
    for h in per_host {
        assert!(h["chain_us"]["p50"].as_f64() > Some(0.0), "{h}");
    }
    // Across the veth and two bridges, b's chain is the longer one.
    let p50 = |i: usize| per_host[i]["chain_us"]["p50"].as_f64().unwrap_or(0.0);
    assert!(p50(1) > p50(0), "a {} µs, b {} µs", p50(0), p50(1));
    let lines: Vec<&str> = said.lines().filter(|l| l.contains("  host ")).collect();
    println!(
        "chain latency per host (p50 a {:.0} µs, b {:.0} µs):\n{}",
        p50(0),
        p50(1),
        lines.join("\n")
    );
    assert_eq!(lines.len(), 2, "{said}");
    drop(hosts);
    assert!(common::shm_files_of(&run_id).is_empty());
}

/// 5 % packet loss on the veth, both ways (nftables in each host's own network
/// namespace; this kernel has no netem for a fixed delay): TCP retransmits, so
/// samples come late, not never. The run completes and says what it cost — late
/// setpoints per host, and the funnels held or their violation reported (exit 1)
/// — never silent.
#[test]
fn a_lossy_link_between_hosts_is_reported_not_silent() {
    let Some(_one) = hosts_test() else {
        return;
    };
    let out = Scratch::new("multihost-lossy");
    let run_id = format!("mhloss{}", std::process::id());
    let hosts = Hosts::new("bmn", 2);
    for (host, dev) in [(0, hosts.veth(1).0), (1, hosts.veth(1).1)] {
        let rules = format!(
            "add table inet bess\n\
             add chain inet bess out {{ type filter hook output priority 0; }}\n\
             add rule inet bess out oifname \"{dev}\" numgen random mod 100 < 5 counter drop\n"
        );
        let mut nft = hosts
            .command(host, "/usr/sbin/nft")
            .args(["-f", "-"])
            .stdin(std::process::Stdio::piped())
            .spawn()
            .expect("nft (nftables) runs");
        nft.stdin
            .take()
            .expect("stdin")
            .write_all(rules.as_bytes())
            .expect("rules");
        assert!(nft.wait().is_ok_and(|s| s.success()), "nft on {dev}");
    }
    let (mut b, _) = start_host_b(&hosts, &run_id, "realtime");
    let a = run_on_a(&hosts, &run_id, "6000", &out);
    let said = String::from_utf8_lossy(&a.stdout).into_owned();
    let code = a.status.code();
    assert!(
        code == Some(0) || code == Some(1),
        "{code:?}: {said}{}",
        String::from_utf8_lossy(&a.stderr)
    );
    let _ = wait_exit(&mut b, Duration::from_secs(30));
    // The fault happened: each end dropped packets.
    let dropped: Vec<u64> = (0..2)
        .map(|host| {
            let list = hosts
                .command(host, "/usr/sbin/nft")
                .args(["list", "table", "inet", "bess"])
                .output()
                .expect("nft list");
            let text = String::from_utf8_lossy(&list.stdout).into_owned();
            text.split("packets ")
                .nth(1)
                .and_then(|r| r.split_whitespace().next())
                .and_then(|n| n.parse().ok())
                .unwrap_or(0)
        })
        .collect();
    assert!(
        dropped.iter().all(|&d| d > 0),
        "packets dropped: {dropped:?}"
    );
    let report = json(&out.join("report.json"));
    let held = report["estimators"]
        .as_array()
        .expect("estimators")
        .iter()
        .all(|e| e["funnel_ratio_max"].as_f64() < Some(1.0));
    // Held: exit 0; left: the violation is the verdict (exit 1).
    assert_eq!(code == Some(0), held, "exit {code:?}, funnels held: {held}");
    let per_host = report["schedulability"]["chain_per_host"]
        .as_array()
        .expect("per host");
    let late_b = per_host[1]["late_setpoints"].as_u64().expect("late");
    assert!(
        late_b > 0,
        "a slow link makes b's setpoints late: {per_host:?}"
    );
    println!(
        "5 % loss both ways ({dropped:?} packets dropped): exit {code:?}, funnels held {held}, host b: {late_b} late setpoints, chain p50 {} µs p99 {} µs; recorder lost {}",
        per_host[1]["chain_us"]["p50"], per_host[1]["chain_us"]["p99"], report["recording"]["lost"]
    );
    drop(hosts);
    assert!(common::shm_files_of(&run_id).is_empty());
}

/// Host b's bridge SIGKILLed mid-run: the plant's bridge sees b's liveliness
/// token go and the plant takes b's batteries out at once as crashed ("its host
/// was lost"), the run goes on with a, ends and exits 8, host b says its bridge
/// ended and exits non-zero, and nothing is left behind.
#[test]
fn a_killed_bridge_loses_its_hosts_agents_and_says_so() {
    let Some(_one) = hosts_test() else {
        return;
    };
    let out = Scratch::new("multihost-bridge-kill");
    let run_id = format!("mhkill{}", std::process::id());
    let hosts = Hosts::new("bmk", 2);
    let (mut b, _) = start_host_b(&hosts, &run_id, "realtime");
    let run = std::thread::scope(|s| {
        let a = s.spawn(|| run_on_a(&hosts, &run_id, "10000", &out));
        std::thread::sleep(Duration::from_secs(4));
        let bridges = common::pids_of(&run_id, &["bess-bridge"]);
        assert_eq!(bridges.len(), 2, "{bridges:?}");
        // b's: the one whose command line names host b.
        let b_bridge = bridges
            .into_iter()
            .find(|pid| {
                std::fs::read(format!("/proc/{pid}/cmdline"))
                    .is_ok_and(|c| String::from_utf8_lossy(&c).contains("\0b\0"))
            })
            .expect("host b's bridge");
        assert!(bess_bus::process::sys::signal(
            b_bridge,
            bess_bus::process::sys::SIGKILL
        ));
        a.join().expect("run thread")
    });
    let said = format!(
        "{}{}",
        String::from_utf8_lossy(&run.stdout),
        String::from_utf8_lossy(&run.stderr)
    );
    let b_status = wait_exit(&mut b, Duration::from_secs(60));
    assert!(!b_status.success(), "host b lost its bridge: {b_status}");
    let report = json(&out.join("report.json"));
    // The plant's bridge saw host b go and told the plant, as the launcher tells
    // a crash: b's batteries departed at once, each crash says how.
    let crashes = report["supervision"]["crashes"]
        .as_array()
        .cloned()
        .unwrap_or_default();
    let lost: Vec<u64> = crashes
        .iter()
        .filter(|c| {
            c["how"]
                .as_str()
                .is_some_and(|h| h.contains("host was lost"))
        })
        .filter_map(|c| c["battery"].as_u64())
        .collect();
    assert_eq!(lost, [3, 4], "{crashes:?}\n{said}");
    let deaths = serde_json::to_string(&crashes).unwrap_or_default();
    assert_eq!(report["ticks"], 10_000, "the run went on with host a");
    // A fault of the rig: exit 8, and the report's failures say which batteries.
    assert_eq!(run.status.code(), Some(8), "{said}");
    assert!(
        report["failures"]
            .to_string()
            .contains("battery 3: its host was lost"),
        "{}",
        report["failures"]
    );
    for e in report["estimators"].as_array().expect("estimators") {
        assert!(
            e["funnel_ratio_max"].as_f64() < Some(1.0),
            "{}",
            e["estimator"]
        );
    }
    println!(
        "bridge of host b killed: the plant departed {deaths}; run exit {:?}",
        run.status.code()
    );
    drop(hosts);
    assert!(common::pids_of(&run_id, &["bess-agent", "bess-bridge", "bess-plant"]).is_empty());
    assert!(common::shm_files_of(&run_id).is_empty());
}

/// Placement mistakes stop a run before anything starts (no root needed): a
/// hosts file with a wrong field names it, and a timeline that kills or restarts
/// an agent on another host is refused (the plant can signal only its own host's
/// processes).
#[test]
fn bad_placements_are_refused_before_anything_starts() {
    let dir = Scratch::new("multihost-bad");
    std::fs::create_dir_all(&*dir).expect("scratch dir");
    let bad = dir.join("bad.toml");
    let out = dir.join("out");
    let out = out.to_str().unwrap_or("");
    std::fs::write(
        &bad,
        "[[hosts]]\nname = \"a\"\nendpoint = \"tcp/0.0.0.0:7447\"\nplant = true\nagents = [1, 2, 3, 4]\n",
    )
    .expect("write");
    let run = common::bess_hil(&[
        "run",
        "default",
        "--hosts",
        bad.to_str().unwrap_or(""),
        "--out",
        out,
    ]);
    let err = common::text(&run.stderr);
    assert_eq!(run.status.code(), Some(2), "{err}");
    assert!(
        err.contains("hosts[0].endpoint") && err.contains("every interface"),
        "{err}"
    );
    assert!(
        !Path::new(out).exists(),
        "refused before anything is written"
    );
    let three = Path::new(env!("CARGO_MANIFEST_DIR")).join("config/hosts/default-three-hosts.toml");
    let run = common::bess_hil(&[
        "run",
        "fault-kill-restart",
        "--hosts",
        three.to_str().unwrap_or(""),
        "--out",
        out,
    ]);
    let err = common::text(&run.stderr);
    assert_eq!(run.status.code(), Some(2), "{err}");
    assert!(err.contains("runs on another host"), "{err}");
    // `host` on the plant's host, or a name the file lacks: refused, saying why.
    let two = two_hosts_file();
    let two = two.to_str().unwrap_or("");
    for (name, why) in [("a", "runs the plant"), ("z", "no host \"z\"")] {
        let out = common::bess_hil(&[
            "host",
            name,
            "--hosts",
            two,
            "--scenario",
            "default",
            "--run-id",
            "x",
        ]);
        let err = common::text(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{name}: {err}");
        assert!(err.contains(why), "{name}: {err}");
    }
}
