//! Benchmark 7, across two simulated hosts: lockstep `default` with its agents on
//! the plant's host vs on another host, what the bridges add to a tick and to a
//! chain's sample vs a raw zenoh ping-pong over the same veth, and the bridges
//! alone (`bess-bus-pingpong`) without the runtime.

use crate::common::{f, ratio, read, scenario, tmp, Opts};
use crate::hosts::Hosts;
use crate::HIL;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::Duration;

/// `bess-hil run default --mode lockstep --ticks N` on host 0 of `h` (with
/// `hosts_file`: across hosts); its ticks per second, and with `record` the
/// run's report (without, nothing is recorded).
fn lockstep_on(
    h: &Hosts,
    hosts_file: Option<&Path>,
    ticks: u64,
    tag: &str,
    record: bool,
) -> (f64, Value) {
    let dir = tmp(tag);
    let summary = dir.join("summary.json");
    let mut c = h.command(0, HIL);
    c.args(["run", "default", "--mode", "lockstep"])
        .args(["--ticks", &ticks.to_string(), "--run-id", tag, "--out"])
        .arg(&dir)
        .arg("--json")
        .arg(&summary);
    if !record {
        c.arg("--no-record");
    }
    if let Some(f) = hosts_file {
        c.arg("--hosts").arg(f);
    }
    let out = c.output().expect("bess-hil run");
    assert!(
        out.status.success(),
        "{tag}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let wall = f(&read(&summary)["timing"]["wall_s"]);
    let report = if record {
        read(&dir.join("report.json"))
    } else {
        Value::Null
    };
    std::fs::remove_dir_all(&dir).ok();
    (ticks as f64 / wall, report)
}

/// The binaries benchmark 7 needs besides bess-hil, built next to it.
struct Binaries {
    bridge: PathBuf,
    zenoh_pingpong: PathBuf,
    bus_pingpong: PathBuf,
}

impl Binaries {
    /// The three, or `None` if one is not built.
    fn built() -> Option<Binaries> {
        let b = Binaries {
            bridge: Path::new(HIL).with_file_name("bess-bridge"),
            zenoh_pingpong: Path::new(HIL).with_file_name("bess-zenoh-pingpong"),
            bus_pingpong: Path::new(HIL).with_file_name("bess-bus-pingpong"),
        };
        (b.bridge.exists() && b.zenoh_pingpong.exists() && b.bus_pingpong.exists()).then_some(b)
    }
}

/// What benchmark 7 measured, for its figures.
struct AcrossHosts {
    ticks: u64,
    /// Lockstep ticks/s with the 4 agents on the plant's host, with battery 4 on
    /// another host, and with all 4 there.
    local: f64,
    one: f64,
    all: f64,
    /// The recorded run's chain latency per host (battery 4 on another host).
    chains: Value,
    /// `bess-bus-pingpong` on one host without bridges, and across the bridges.
    bare_local: Value,
    bare_bridged: Value,
    /// Raw zenoh ping-pong over the same veth.
    raw: Value,
}

/// Benchmark 7: lockstep with the agents on another host, and the bridge's
/// round trip against raw zenoh's.
pub fn multi_host(o: &Opts) -> Value {
    if !bess_run::process::sys::is_root() {
        println!("7. across hosts: skipped (network namespaces need root)");
        return json!({"skipped": "needs root"});
    }
    let Some(bin) = Binaries::built() else {
        println!("7. across hosts: skipped (cargo build --release -p bess-bridge-process first)");
        return json!({"skipped": "bess-bridge not built"});
    };
    let ticks: u64 = if o.quick { 3_000 } else { 10_000 };
    let h = Hosts::new("bbh", 2);
    let dir = tmp("bhosts");
    let (local, _) = lockstep_on(&h, None, ticks, "bhlocal", false);
    let (remote, chains) = agents_on_another_host(&h, &dir, ticks);
    let bare_local = bridges_alone(&h, &dir, &bin, ticks, "bhbusl", 0, false);
    let bare_bridged = bridges_alone(&h, &dir, &bin, ticks, "bhbusb", 1, true);
    let raw = raw_zenoh(&h, &bin, ticks);
    std::fs::remove_dir_all(&dir).ok();
    AcrossHosts {
        ticks,
        local,
        one: remote[0],
        all: remote[1],
        chains,
        bare_local,
        bare_bridged,
        raw,
    }
    .report()
}

/// Lockstep ticks/s with battery 4 alone on host b (a tick is then one bridged
/// round trip plant → remote agent → plant, the local agents' chains running
/// beside it) and with all four on b (a tick's whole fan-out through the
/// bridges); and the per-host chain latency of one recorded run of the first
/// placement. Writes each placement's hosts file into `dir`.
fn agents_on_another_host(h: &Hosts, dir: &Path, ticks: u64) -> (Vec<f64>, Value) {
    let mut remote = Vec::new();
    let mut chains = Value::Null;
    for (tag, plant_agents, agents) in [
        ("bhone", "[1, 2, 3]", "[4]"),
        ("bhall", "[]", "[1, 2, 3, 4]"),
    ] {
        let file = dir.join(format!("{tag}.toml"));
        std::fs::write(
            &file,
            format!(
                "[[hosts]]\nname = \"a\"\nendpoint = \"tcp/10.213.1.1:7447\"\nplant = true\nagents = {plant_agents}\n\n\
                 [[hosts]]\nname = \"b\"\nendpoint = \"tcp/10.213.1.2:7447\"\nagents = {agents}\n"
            ),
        )
        .expect("hosts file");
        remote.push(run_across(h, &file, ticks, tag, false).0);
        if tag == "bhone" {
            // The same placement once more, recorded: the per-host chain latency
            // of one run (battery 4 through the bridges, 1–3 beside it on one
            // host) gives the bridges' share per sample, p50 against p50.
            let (_, report) = run_across(h, &file, ticks, "bhrec", true);
            chains = report["schedulability"]["chain_per_host"].clone();
        }
    }
    (remote, chains)
}

/// Host b's part of run `run_id`, then the run on host a.
fn run_across(h: &Hosts, file: &Path, ticks: u64, run_id: &str, record: bool) -> (f64, Value) {
    let mut b = h
        .command(1, HIL)
        .args(["host", "b", "--hosts"])
        .arg(file)
        .args(["--scenario", "default", "--run-id", run_id])
        .args(["--mode", "lockstep"])
        .stdout(Stdio::null())
        .spawn()
        .expect("bess-hil host b");
    // Its bridge listens within a second; the run's bridge connects to it.
    std::thread::sleep(Duration::from_secs(2));
    let run = lockstep_on(h, Some(file), ticks, run_id, record);
    let _ = b.wait();
    run
}

/// The bridges alone, without the runtime: `bess-bus-pingpong` poses as the
/// plant on host a and as battery 4's agent on host `echo_host` (no work, an
/// answer per measurement) over the run's own services, with a bess-bridge on
/// each host if `bridged` (both halves on host a without bridges: iceoryx2's
/// round trip). The ping side's JSON summary.
fn bridges_alone(
    h: &Hosts,
    dir: &Path,
    bin: &Binaries,
    ticks: u64,
    run_id: &str,
    echo_host: usize,
    bridged: bool,
) -> Value {
    let one = dir.join("bhone.toml");
    let bridges: Vec<std::process::Child> = [(0, "a"), (1, "b")]
        .iter()
        .filter(|_| bridged)
        .map(|&(i, name)| {
            h.command(i, &bin.bridge)
                .args(["--scenario", &scenario("default"), "--host", name])
                .arg("--hosts")
                .arg(&one)
                .args(["--run-id", run_id])
                .stdout(Stdio::null())
                .spawn()
                .expect("bess-bridge")
        })
        .collect();
    let mut echo = h
        .command(echo_host, &bin.bus_pingpong)
        .args(["echo", run_id, "4", "4"])
        .stdout(Stdio::null())
        .spawn()
        .expect("echo");
    let ping = h
        .command(0, &bin.bus_pingpong)
        .args(["ping", run_id, "4", "4", &ticks.to_string()])
        .output()
        .expect("ping");
    let _ = echo.wait();
    for mut b in bridges {
        let _ = b.wait();
    }
    serde_json::from_slice(&ping.stdout).unwrap_or(Value::Null)
}

/// Raw zenoh over the same veth, a sample of a measurement's size: the ping
/// side's JSON summary.
fn raw_zenoh(h: &Hosts, bin: &Binaries, ticks: u64) -> Value {
    let mut pong = h
        .command(1, &bin.zenoh_pingpong)
        .args(["pong", "tcp/10.213.1.2:7448"])
        .stdout(Stdio::null())
        .spawn()
        .expect("pong");
    std::thread::sleep(Duration::from_millis(500));
    let ping = h
        .command(0, &bin.zenoh_pingpong)
        .args(["ping", "tcp/10.213.1.2:7448", &ticks.to_string(), "120"])
        .output()
        .expect("ping");
    let _ = pong.kill();
    let _ = pong.wait();
    serde_json::from_slice(&ping.stdout).unwrap_or(Value::Null)
}

impl AcrossHosts {
    /// Prints benchmark 7's figures; its JSON row.
    fn report(&self) -> Value {
        let AcrossHosts {
            ticks,
            local,
            one,
            all,
            ref chains,
            ref bare_local,
            ref bare_bridged,
            ref raw,
        } = *self;
        let chain_p50 = |i: usize| f(&chains[i]["chain_us"]["p50"]);
        let (local_p50, bridged_p50) = (chain_p50(0), chain_p50(1));
        let (bare_p50, bare_local_p50) = (f(&bare_bridged["p50_us"]), f(&bare_local["p50_us"]));
        let us = |rate: f64| 1e6 / rate;
        let (one_us, all_us) = (us(one) - us(local), us(all) - us(local));
        let (raw_p50, raw_mean) = (f(&raw["p50_us"]), f(&raw["mean_us"]));
        let floor = raw_p50 + 2.0 * bare_local_p50;
        println!(
            "7. one recorded run, battery 4 on another host: chain p50 {bridged_p50:.0} µs vs batteries 1–3 on the plant's host {local_p50:.0} µs: the bridges add {:.0} µs per sample = {:.2}× raw zenoh's p50 round trip (goal ≤ 1.3×)",
            bridged_p50 - local_p50,
            ratio(bridged_p50 - local_p50, raw_p50)
        );
        println!(
            "7. the bridges alone (bess-bus-pingpong as plant on a and battery 4 on b, nothing else running): round trip p50 {bare_p50:.0} µs (p99 {:.0}) vs raw zenoh's p50 {raw_p50:.0} µs = {:.2}× (goal ≤ 1.3×); the same two halves on one host without bridges: p50 {bare_local_p50:.0} µs (p99 {:.0}). A bridged trip is raw zenoh's plus two one-host round trips' hand-offs (to the bridge and from it, on each host): {floor:.0} µs = {:.2}× raw zenoh; the bridges' own work is the remaining {:.0} µs",
            f(&bare_bridged["p99_us"]),
            ratio(bare_p50, raw_p50),
            f(&bare_local["p99_us"]),
            ratio(floor, raw_p50),
            bare_p50 - floor
        );
        println!(
            "7. lockstep default on the plant's host: {local:.0} ticks/s ({:.0} µs/tick); battery 4 on another host: {one:.0} ticks/s, the bridged round trip plant → agent 4 → plant adds {one_us:.0} µs a tick on average vs raw zenoh ping-pong's mean {raw_mean:.0} µs (p50 {raw_p50:.0}, p99 {:.0}) on the same veth: {:.2}×; all 4 on another host: {all:.0} ticks/s = {:.2}× the local rate, the bridges add {all_us:.0} µs per tick = {:.2}× the raw mean round trip",
            us(local),
            f(&raw["p99_us"]),
            ratio(one_us, raw_mean),
            all / local,
            ratio(all_us, raw_mean)
        );
        json!({"ticks": ticks, "local_ticks_per_s": local,
               "one_remote_ticks_per_s": one, "one_remote_bridged_us": one_us,
               "all_remote_ticks_per_s": all, "all_remote_bridged_us": all_us,
               "raw_zenoh": raw,
               "one_remote_chain_p50_us": {"plant_host": local_p50, "remote_host": bridged_p50},
               "round_trip_p50_vs_raw_zenoh": ratio(bridged_p50 - local_p50, raw_p50),
               "bare_bridges": bare_bridged, "bare_one_host": bare_local,
               "bare_round_trip_p50_vs_raw_zenoh": ratio(bare_p50, raw_p50),
               "bare_floor_p50_vs_raw_zenoh": ratio(floor, raw_p50),
               "round_trip_mean_vs_raw_zenoh": ratio(one_us, raw_mean),
               "fan_out_mean_vs_raw_zenoh": ratio(all_us, raw_mean)})
    }
}
