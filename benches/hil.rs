//! The runtime's benchmarks, each a ratio against a baseline measured in the same
//! invocation (absolute times drift on this VM): `cargo bench --bench hil`.
//!
//! 1. IPC chain: the plant→agent→plant round trip of a lockstep run vs a raw
//!    iceoryx2 ping-pong with the same fan-out, blocking waits and placement.
//! 2. Plant loop at 1 kHz with 12 agents + recorder vs a bare clock_nanosleep loop
//!    run at the same time (same load, same scheduling class).
//! 3. Recorder: the highest synthetic load it records without loss vs a raw `mcap`
//!    writer of the same messages; zero drops at 64 agents × 1 kHz.
//! 4. Lockstep throughput for 4, 12, 32, 64 agents vs the in-process `sim`.
//! 5. Scale: the highest plant rate at which 16, 32 and 64 agents run with a miss
//!    rate within 1.5× of the bare loop's at that rate.
//! 6. Live view: the plant loop of 2. (Case 4, 1 kHz) without and with `--live`
//!    and a connected WebSocket client (tests/live/client.mjs), each against its
//!    own same-run bare loop; and what the observer forwarded and dropped.
//!
//! 7. Across hosts (root; two simulated hosts, `tests/common/hosts.rs`): lockstep
//!    `default` with its 4 agents on the plant's host vs with battery 4 alone on
//!    another host (a tick is then one bridged round trip plant → agent → plant)
//!    and with all 4 there (a tick's whole fan-out through the bridges); what the
//!    bridges add to a tick vs a raw zenoh ping-pong (`bess-zenoh-pingpong`) over
//!    the same veth; and the bridges alone, without the runtime
//!    (`bess-bus-pingpong` as the plant on one host and battery 4 on the other),
//!    against the same raw ping-pong. Needs
//!    `cargo build --release -p bess-bridge-process` first.
//!
//! Flags (after `--`): `--quick` (shorter runs), `--only 1,3`, `--out FILE`
//! (default target/bench-hil.json), `--fifo PRIO` (SCHED_FIFO for the plant and the
//! baselines in 2 and 5, if the OS allows it).

use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const HIL: &str = env!("CARGO_BIN_EXE_bess-hil");

/// Simulated hosts, shared with the multi-host tests.
#[path = "../tests/common/hosts.rs"]
#[allow(dead_code)]
mod hosts;
/// The tests' child-process helpers (the hosts' link emulator uses them).
#[path = "../tests/common/procs.rs"]
#[allow(dead_code)]
mod procs;
/// The recorder binary, built next to bess-hil (`cargo build --release` builds both).
fn recorder_bin() -> PathBuf {
    Path::new(HIL).with_file_name("bess-recorder")
}

struct Opts {
    quick: bool,
    only: Vec<u32>,
    out: PathBuf,
    fifo: Option<i32>,
}

fn parse() -> Opts {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let value = |flag: &str| {
        args.iter()
            .position(|a| a == flag)
            .and_then(|i| args.get(i + 1).cloned())
    };
    Opts {
        quick: args.iter().any(|a| a == "--quick"),
        only: value("--only")
            .map(|s| s.split(',').filter_map(|x| x.parse().ok()).collect())
            .unwrap_or_default(),
        out: value("--out").map(PathBuf::from).unwrap_or_else(|| {
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target/bench-hil.json")
        }),
        fifo: value("--fifo").and_then(|s| s.parse().ok()),
    }
}

fn scenario(name: &str) -> String {
    format!(
        "{}/config/scenarios/{name}.toml",
        env!("CARGO_MANIFEST_DIR")
    )
}

fn tmp(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("bess-bench-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

fn hil(args: &[&str]) -> Value {
    let o = Command::new(HIL).args(args).output().expect("bess-hil");
    if !o.status.success() {
        panic!(
            "bess-hil {}: {}{}",
            args.join(" "),
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
    }
    Value::Null
}

fn read(path: &Path) -> Value {
    let s = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&s).expect("json")
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

/// A `bess-hil run` with its report.
fn run(name: &str, extra: &[&str], tag: &str) -> Value {
    let dir = tmp(tag);
    let mut args = vec![
        "run",
        name,
        "--run-id",
        tag,
        "--out",
        dir.to_str().unwrap_or(""),
    ];
    args.extend_from_slice(extra);
    let o = Command::new(HIL)
        .args(&args)
        .output()
        .expect("bess-hil run");
    let report = dir.join("report.json");
    if !report.exists() {
        panic!("{name}: {}", String::from_utf8_lossy(&o.stderr));
    }
    let r = read(&report);
    std::fs::remove_dir_all(&dir).ok();
    r
}

fn sleep_baseline(
    rate: f64,
    seconds: f64,
    cpu: Option<usize>,
    fifo: Option<i32>,
    tag: &str,
) -> Value {
    let dir = tmp(tag);
    let out = dir.join("b.json");
    let rate = rate.to_string();
    let secs = seconds.to_string();
    let mut args = vec!["baseline", "sleep", "--rate-hz", &rate, "--seconds", &secs];
    let (c, p);
    if let Some(cpu) = cpu {
        c = cpu.to_string();
        args.extend(["--cpu", &c]);
    }
    if let Some(fifo) = fifo {
        p = fifo.to_string();
        args.extend(["--fifo", &p]);
    }
    args.extend(["--json", out.to_str().unwrap_or("")]);
    hil(&args);
    let v = read(&out);
    std::fs::remove_dir_all(&dir).ok();
    v
}

fn ratio(a: f64, b: f64) -> f64 {
    if b > 0.0 {
        a / b
    } else {
        f64::NAN
    }
}

/// 1. The lockstep chain vs raw ping-pong, same core and across cores.
fn ipc_chain(o: &Opts) -> Value {
    let ticks = if o.quick { 5_000 } else { 20_000 };
    let mut rows = Vec::new();
    for (placement, agent_cpu) in [("same core", "0"), ("cross core", "1")] {
        let r = run(
            "default",
            &[
                "--mode",
                "lockstep",
                "--no-record",
                "--ticks",
                &ticks.to_string(),
                "--plant-cpu",
                "0",
                "--agent-cpus",
                agent_cpu,
            ],
            &format!("chain{agent_cpu}"),
        );
        let t = &r["timing"];
        let dir = tmp("pp");
        let out = dir.join("pp.json");
        hil(&[
            "baseline",
            "pingpong",
            "--peers",
            "4",
            "--rounds",
            &ticks.to_string(),
            "--ping-cpu",
            "0",
            "--pong-cpu",
            agent_cpu,
            "--json",
            out.to_str().unwrap_or(""),
        ]);
        let pp = read(&out);
        std::fs::remove_dir_all(&dir).ok();
        let row = json!({
            "placement": placement,
            "chain_p50_us": t["chain_p50_us"], "chain_p99_us": t["chain_p99_us"],
            "raw_p50_us": pp["p50"], "raw_p99_us": pp["p99"],
            "ratio_p50": ratio(f(&t["chain_p50_us"]), f(&pp["p50"])),
            "ratio_p99": ratio(f(&t["chain_p99_us"]), f(&pp["p99"])),
        });
        println!(
            "1. IPC chain ({placement}, 4 agents): p50 {:.1} µs vs raw ping-pong {:.1} µs = {:.2}×; p99 {:.1} vs {:.1} µs = {:.2}×  (goal ≤ 1.5×)",
            f(&row["chain_p50_us"]), f(&row["raw_p50_us"]), f(&row["ratio_p50"]),
            f(&row["chain_p99_us"]), f(&row["raw_p99_us"]), f(&row["ratio_p99"])
        );
        rows.push(row);
    }
    json!(rows)
}

/// 2. The 12-agent plant loop vs a bare loop running at the same time.
fn plant_loop(o: &Opts) -> Value {
    let seconds = if o.quick { 5.0 } else { 10.0 };
    let (r, base, _) = plant_beside_bare_loop(o, seconds, (false, false), "bplant");
    let t = &r["timing"];
    let miss = f(&t["deadline_misses"]) / f(&t["ticks"]);
    let row = json!({
        "controls": if o.fifo.is_some() { "plant and bare loop on CPU 1, SCHED_FIFO; agents on CPU 0" } else { "SCHED_OTHER, unpinned" },
        "plant_p99_us": t["lateness_p99_us"], "bare_p99_us": base["lateness"]["p99"],
        "plant_miss_rate": miss, "bare_miss_rate": base["miss_rate"],
        "ratio_p99": ratio(f(&t["lateness_p99_us"]), f(&base["lateness"]["p99"])),
        "ratio_miss": ratio(miss, f(&base["miss_rate"])),
        "recorder_lost": r["recording"]["lost"],
    });
    println!(
        "2. plant loop, 12 agents + recorder at 1 kHz ({}): p99 {:.1} µs vs bare loop {:.1} µs = {:.2}× (goal ≤ 2×); miss rate {:.3} % vs {:.3} % = {:.2}× (goal ≤ 1.5×); recorder lost {}",
        row["controls"].as_str().unwrap_or(""), f(&row["plant_p99_us"]), f(&row["bare_p99_us"]), f(&row["ratio_p99"]),
        100.0 * miss, 100.0 * f(&row["bare_miss_rate"]), f(&row["ratio_miss"]), row["recorder_lost"]
    );
    row
}

/// One Case 4 run at 1 kHz beside a bare loop (with `--fifo`: plant and bare loop
/// on CPU 1 under SCHED_FIFO, agents on CPU 0); with `live`, also the observer,
/// and with `client` a WebSocket client on it. Returns the report, the bare loop
/// and the observer's counters.
fn plant_beside_bare_loop(
    o: &Opts,
    seconds: f64,
    (live, client): (bool, bool),
    tag: &str,
) -> (Value, Value, Value) {
    let ticks = ((seconds + 2.0) * 1000.0) as u64;
    let dir = tmp(tag);
    let mut args: Vec<String> = ["run", "case4-12-bess", "--ticks", &ticks.to_string()]
        .iter()
        .map(|s| s.to_string())
        .collect();
    args.extend([
        "--run-id".into(),
        tag.into(),
        "--out".into(),
        dir.display().to_string(),
    ]);
    // A free port for the observer (released just before it binds it).
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map_or(18765, |a| a.port());
    if live {
        args.extend(["--live".into(), format!("127.0.0.1:{port}")]);
    }
    if let Some(p) = o.fifo {
        args.extend([
            "--fifo".into(),
            p.to_string(),
            "--plant-cpu".into(),
            "1".into(),
            "--agent-cpus".into(),
            "0".into(),
        ]);
    }
    let mut child = Command::new(HIL)
        .args(&args)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("run");
    std::thread::sleep(Duration::from_millis(1500));
    let client = (live && client).then(|| {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/live");
        if !dir.join("node_modules").exists() {
            let ok = Command::new("npm")
                .args(["ci", "--no-audit", "--no-fund"])
                .current_dir(&dir)
                .status()
                .is_ok_and(|s| s.success());
            assert!(ok, "npm ci in {} failed", dir.display());
        }
        Command::new("node")
            .arg(dir.join("client.mjs"))
            .arg(format!("ws://127.0.0.1:{port}"))
            .arg(std::env::temp_dir().join(format!("bess-bench-client-{tag}.json")))
            .arg((seconds + 30.0).to_string())
            .stdout(Stdio::null())
            .spawn()
            .expect("node client")
    });
    let cpu = o.fifo.map(|_| 1);
    let base = sleep_baseline(1000.0, seconds, cpu, o.fifo, &format!("{tag}loop"));
    let _ = child.wait();
    let client_file = std::env::temp_dir().join(format!("bess-bench-client-{tag}.json"));
    // What the client received: proof that it was connected through the run.
    let received = client.map(|mut c| {
        let _ = c.wait();
        let seen = read(&client_file);
        seen["topics"].as_object().map_or(0, |t| {
            t.values()
                .filter_map(|v| v["messages"].as_array())
                .map(Vec::len)
                .sum::<usize>()
        })
    });
    let _ = std::fs::remove_file(&client_file);
    let r = read(&dir.join("report.json"));
    let mut observer = if live {
        read(&dir.join("live.json"))
    } else {
        Value::Null
    };
    if let Some(n) = received {
        assert!(n > 0, "the WebSocket client received nothing");
        observer["client_received"] = json!(n);
    }
    std::fs::remove_dir_all(&dir).ok();
    (r, base, observer)
}

fn live_view(o: &Opts) -> Value {
    let seconds = if o.quick { 5.0 } else { 10.0 };
    let mut rows = Vec::new();
    let configs = [
        ((false, false), "blivebare", "off"),
        ((true, false), "bliveonly", "on, no client"),
        ((true, true), "bliveon", "on, client connected"),
    ];
    for ((live, client), tag, what) in configs {
        let (r, base, observer) = plant_beside_bare_loop(o, seconds, (live, client), tag);
        let t = &r["timing"];
        let miss = f(&t["deadline_misses"]) / f(&t["ticks"]);
        let sum = |k: &str| -> u64 {
            observer["channels"]
                .as_object()
                .map_or(0, |c| c.values().filter_map(|v| v[k].as_u64()).sum())
        };
        let row = json!({
            "live": live, "client": client,
            "plant_p99_us": t["lateness_p99_us"], "bare_p99_us": base["lateness"]["p99"],
            "plant_miss_rate": miss, "bare_miss_rate": base["miss_rate"],
            "ratio_p99": ratio(f(&t["lateness_p99_us"]), f(&base["lateness"]["p99"])),
            "ratio_miss": ratio(miss, f(&base["miss_rate"])),
            "recorder_lost": r["recording"]["lost"],
            "observer": if live { json!({
                "received": sum("received"), "forwarded": sum("forwarded"),
                "downsampled": sum("downsampled"), "lost": sum("lost"),
                "rate_hz": observer["rate_hz"], "cpu_utilisation": observer["cpu_utilisation"],
                "client_received": observer["client_received"],
            }) } else { Value::Null },
        });
        println!(
            "6. live view {}: plant p99 {:.1} µs vs bare loop {:.1} µs = {:.2}×; miss rate {:.3} % vs {:.3} % = {:.2}×; recorder lost {}{}{}",
            what,
            f(&row["plant_p99_us"]), f(&row["bare_p99_us"]), f(&row["ratio_p99"]),
            100.0 * miss, 100.0 * f(&row["bare_miss_rate"]), f(&row["ratio_miss"]), row["recorder_lost"],
            if live { format!("; observer received {}, forwarded {}, downsampled {}, lost {}, {:.1} % of a CPU", sum("received"), sum("forwarded"), sum("downsampled"), sum("lost"), 100.0 * f(&observer["cpu_utilisation"])) } else { String::new() },
            if client { format!("; the client received {}", observer["client_received"]) } else { String::new() }
        );
        rows.push(row);
    }
    let (off, alone, on) = (&rows[0], &rows[1], &rows[2]);
    println!(
        "6. live view off / on / on with a client: p99 ratio {:.2}× / {:.2}× / {:.2}×, miss ratio {:.2}× / {:.2}× / {:.2}× (each against its own same-run bare loop)",
        f(&off["ratio_p99"]), f(&alone["ratio_p99"]), f(&on["ratio_p99"]),
        f(&off["ratio_miss"]), f(&alone["ratio_miss"]), f(&on["ratio_miss"])
    );
    json!(rows)
}

/// The raw mcap writer: `n` messages of the recorder's load mix (a measurement, a
/// setpoint and a telemetry sample per battery and tick), CDR + zstd, 1 MiB chunks.
fn raw_mcap(n: u64, dir: &Path) -> f64 {
    use bess_bus::{MeasurementMsg, SetpointMsg, TelemetryMsg};
    use bess_recorder::Ros2Message;
    let path = dir.join("raw.mcap");
    let file = std::io::BufWriter::new(std::fs::File::create(&path).expect("raw.mcap"));
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .compression_threads(0)
        .chunk_size(Some(1 << 20))
        .create(file)
        .expect("writer");
    let mut channel = |name: &str, schema: String, channel: bess_bus::Channel| {
        let topic = channel.topic();
        let s = w
            .add_schema(name, "ros2msg", schema.as_bytes())
            .expect("schema");
        w.add_channel(s, &topic, "cdr", &Default::default())
            .expect("channel")
    };
    let cm = channel(
        MeasurementMsg::TYPE_NAME,
        MeasurementMsg::schema(),
        bess_bus::Channel::Measurement(1),
    );
    let cs = channel(
        SetpointMsg::TYPE_NAME,
        SetpointMsg::schema(),
        bess_bus::Channel::Setpoint,
    );
    let ct = channel(
        TelemetryMsg::TYPE_NAME,
        TelemetryMsg::schema(),
        bess_bus::Channel::Telemetry,
    );
    let t0 = Instant::now();
    for k in 0..n {
        let (ch, data) = match k % 3 {
            0 => {
                let mut m = MeasurementMsg::default();
                m.header.tick = k;
                m.soc = 0.5;
                (cm, bess_recorder::encode(&m).expect("cdr"))
            }
            1 => {
                let mut sp = SetpointMsg::default();
                sp.header.tick = k;
                sp.power = 0.1;
                (cs, bess_recorder::encode(&sp).expect("cdr"))
            }
            _ => {
                let mut te = TelemetryMsg::default();
                te.header.tick = k;
                (ct, bess_recorder::encode(&te).expect("cdr"))
            }
        };
        let h = mcap::records::MessageHeader {
            channel_id: ch,
            sequence: k as u32,
            log_time: k,
            publish_time: k,
        };
        w.write_to_known_channel(&h, &data).expect("write");
    }
    w.finish().expect("finish");
    n as f64 / t0.elapsed().as_secs_f64()
}

/// 3. The recorder under synthetic load at rising rates vs the raw writer.
fn recorder(o: &Opts) -> Value {
    let dir = tmp("rec");
    let raw = raw_mcap(if o.quick { 200_000 } else { 1_000_000 }, &dir);
    let seconds = if o.quick { 2.0 } else { 4.0 };
    let mut rows = Vec::new();
    let mut sustained = 0.0f64;
    for rate in [1000.0, 2000.0, 3000.0, 4000.0, 5000.0, 6000.0, 8000.0] {
        let run_id = format!("rec{}", rate as u64);
        let out = dir.join(format!("{run_id}.mcap"));
        let mut rec = Command::new(recorder_bin())
            .args([
                "--scenario",
                &scenario("scale-64"),
                "--run-id",
                &run_id,
                "--report-dir",
                dir.to_str().unwrap_or(""),
            ])
            .arg("--out")
            .arg(&out)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("recorder");
        std::thread::sleep(Duration::from_millis(800));
        let t0 = Instant::now();
        hil(&[
            "baseline",
            "flood",
            &scenario("scale-64"),
            "--run-id",
            &run_id,
            "--rate-hz",
            &rate.to_string(),
            "--seconds",
            &seconds.to_string(),
        ]);
        let wall = t0.elapsed().as_secs_f64() - 0.3; // the flood's 0.3 s lead-in
        std::thread::sleep(Duration::from_millis(500));
        // SIGTERM to our own child.
        bess_bus::process::sys::signal(rec.id(), bess_bus::process::sys::SIGTERM);
        let _ = rec.wait();
        let r = read(&dir.join("recording.json"));
        let lost = r["lost"].as_u64().unwrap_or(u64::MAX);
        let msgs = f(&r["messages"]);
        let rate_msgs = msgs / wall;
        if lost == 0 {
            sustained = sustained.max(rate_msgs);
        }
        println!(
            "3. recorder, 64 agents × {rate} Hz: {msgs:.0} messages, {rate_msgs:.0} msg/s, lost {lost}, lag max {:.1} ms, recorder CPU {:.0} %",
            f(&r["lag_max_us"]) / 1e3,
            100.0 * f(&r["cpu_utilisation"])
        );
        rows.push(json!({"rate_hz": rate, "messages_per_s": rate_msgs, "lost": lost, "lag_max_us": r["lag_max_us"], "bytes": r["bytes"]}));
        bess_bus::remove_namespace_files(&run_id);
        if lost > 0 {
            break;
        }
    }
    std::fs::remove_dir_all(&dir).ok();
    println!(
        "3. recorder sustained {sustained:.0} msg/s without loss vs raw mcap writer {raw:.0} msg/s = {:.2}× (goal ≥ 0.5×; the load generator caps the top rate)",
        ratio(sustained, raw)
    );
    json!({"raw_mcap_messages_per_s": raw, "sustained_messages_per_s": sustained, "ratio": ratio(sustained, raw), "trials": rows,
           "zero_drops_at_64x1khz": rows.first().is_some_and(|r| r["lost"] == 0)})
}

/// 4. Lockstep ticks/s vs in-process sim ticks/s, same scenario and ticks.
fn lockstep(o: &Opts) -> Value {
    let ticks: u64 = if o.quick { 3_000 } else { 10_000 };
    let mut rows = Vec::new();
    for (name, n) in [
        ("default", 4),
        ("case4-12-bess", 12),
        ("scale-32", 32),
        ("scale-64", 64),
    ] {
        let t0 = Instant::now();
        let r = run(
            name,
            &[
                "--mode",
                "lockstep",
                "--no-record",
                "--ticks",
                &ticks.to_string(),
            ],
            &format!("ls{n}"),
        );
        let total = t0.elapsed().as_secs_f64();
        let wall = f(&r["timing"]["wall_s"]);
        let lockstep = ticks as f64 / wall;
        // The IPC ceiling: a raw ping-pong round to as many peers (no work at all).
        let dir = tmp("ppls");
        let out = dir.join("pp.json");
        hil(&[
            "baseline",
            "pingpong",
            "--peers",
            &n.to_string(),
            "--rounds",
            &ticks.to_string(),
            "--json",
            out.to_str().unwrap_or(""),
        ]);
        let raw_rounds = f(&read(&out)["rounds_per_s"]);
        std::fs::remove_dir_all(&dir).ok();
        let mut s = bess_config::load(Path::new(&scenario(name)))
            .expect("scenario")
            .scenario;
        s.time.horizon = ticks as f64 * s.time.step;
        let v = bess_config::validate(s, name).expect("valid");
        let t1 = Instant::now();
        let _ = bess_hil::simulate(&v, |_, _| {});
        let sim = ticks as f64 / t1.elapsed().as_secs_f64();
        println!(
            "4. lockstep, {n} agents: {lockstep:.0} ticks/s (whole command {total:.1} s) vs sim {sim:.0} ticks/s: IPC overhead factor {:.1}×; a raw ping-pong round to {n} peers: {raw_rounds:.0}/s = {:.2}× lockstep{}",
            sim / lockstep,
            raw_rounds / lockstep,
            if n == 4 { " (goal ≥ 20 000 ticks/s)" } else { "" }
        );
        rows.push(json!({"agents": n, "lockstep_ticks_per_s": lockstep, "sim_ticks_per_s": sim,
                         "overhead_factor": sim / lockstep, "raw_pingpong_rounds_per_s": raw_rounds}));
    }
    json!(rows)
}

/// Benchmark 5: the highest rate at which N agents keep a miss rate within 1.5× of
/// the bare loop's (+2 ticks of counting noise) over the same duration.
fn scale(o: &Opts) -> Value {
    let seconds = if o.quick { 4.0 } else { 10.0 };
    let mut rows = Vec::new();
    for n in [16, 32, 64] {
        let mut best: Option<f64> = None;
        let mut trials = Vec::new();
        for rate in [1000.0, 500.0, 250.0, 125.0] {
            let base = sleep_baseline(rate, seconds, None, o.fifo, "scalebase");
            let ticks = (rate * seconds) as u64;
            let (rate_s, ticks_s, fifo_s) = (
                rate.to_string(),
                ticks.to_string(),
                o.fifo.map(|p| p.to_string()),
            );
            let mut extra = vec!["--tick-rate-hz", &rate_s, "--ticks", &ticks_s];
            if let Some(p) = &fifo_s {
                extra.extend(["--fifo", p]); // the same scheduling class as its baseline
            }
            let r = run(&format!("scale-{n}"), &extra, &format!("sc{n}"));
            let misses = f(&r["timing"]["deadline_misses"]);
            let base_misses = f(&base["misses"]);
            let ok = misses <= 1.5 * base_misses + 2.0;
            println!(
                "5. {n} agents at {rate} Hz: {misses} misses in {ticks} ticks vs bare loop {base_misses} → {}",
                if ok { "within 1.5×" } else { "over" }
            );
            trials.push(json!({"rate_hz": rate, "misses": misses, "bare_misses": base_misses, "ticks": ticks, "ok": ok}));
            if ok {
                best = Some(rate);
                break;
            }
        }
        println!(
            "5. {n} agents: highest rate within 1.5× of the bare loop: {}",
            best.map_or("none tried".into(), |r| format!("{r} Hz"))
        );
        rows.push(json!({"agents": n, "highest_rate_hz": best, "trials": trials}));
    }
    json!(rows)
}

/// `bess-hil run default --mode lockstep --ticks N` on host 0 of `h` (with
/// `hosts_file`: across hosts); its ticks per second, and with `record` the
/// run's report (without, nothing is recorded).
fn lockstep_on(
    h: &hosts::Hosts,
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

/// Benchmark 7: lockstep with the agents on another host, and the bridge's
/// round trip against raw zenoh's.
fn multi_host(o: &Opts) -> Value {
    if !bess_bus::process::sys::is_root() {
        println!("7. across hosts: skipped (network namespaces need root)");
        return json!({"skipped": "needs root"});
    }
    let bridge = Path::new(HIL).with_file_name("bess-bridge");
    let pingpong = Path::new(HIL).with_file_name("bess-zenoh-pingpong");
    let bus_pingpong = Path::new(HIL).with_file_name("bess-bus-pingpong");
    if !bridge.exists() || !pingpong.exists() || !bus_pingpong.exists() {
        println!("7. across hosts: skipped (cargo build --release -p bess-bridge-process first)");
        return json!({"skipped": "bess-bridge not built"});
    }
    let ticks: u64 = if o.quick { 3_000 } else { 10_000 };
    let h = hosts::Hosts::new("bbh", 2);
    let dir = tmp("bhosts");
    let (local, _) = lockstep_on(&h, None, ticks, "bhlocal", false);
    // Battery 4 alone on host b: a tick is then one bridged round trip
    // plant → remote agent → plant (the local agents' chains run beside it);
    // all four on b: a tick's whole fan-out through the bridges.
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
        // Host b's part of run `run_id`, then the run on host a.
        let across = |run_id: &str, record: bool| {
            let mut b = h
                .command(1, HIL)
                .args(["host", "b", "--hosts"])
                .arg(&file)
                .args(["--scenario", "default", "--run-id", run_id])
                .args(["--mode", "lockstep"])
                .stdout(Stdio::null())
                .spawn()
                .expect("bess-hil host b");
            // Its bridge listens within a second; the run's bridge connects to it.
            std::thread::sleep(Duration::from_secs(2));
            let run = lockstep_on(&h, Some(&file), ticks, run_id, record);
            let _ = b.wait();
            run
        };
        remote.push(across(tag, false).0);
        if tag == "bhone" {
            // The same placement once more, recorded: the per-host chain latency
            // of one run (battery 4 through the bridges, 1–3 beside it on one
            // host) gives the bridges' share per sample, p50 against p50.
            let (_, report) = across("bhrec", true);
            chains = report["schedulability"]["chain_per_host"].clone();
        }
    }
    // The bridges alone, without the runtime: `bess-bus-pingpong` poses as the
    // plant on host a and as battery 4's agent on host b (no work, an answer per
    // measurement) over the run's own services, with a bess-bridge on each host;
    // and both halves on host a without bridges (iceoryx2's round trip).
    let bus = |run_id: &str, echo_host: usize, bridged: bool| -> Value {
        let one = dir.join("bhone.toml");
        let bridges: Vec<std::process::Child> = [(0, "a"), (1, "b")]
            .iter()
            .filter(|_| bridged)
            .map(|&(i, name)| {
                h.command(i, &bridge)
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
            .command(echo_host, &bus_pingpong)
            .args(["echo", run_id, "4", "4"])
            .stdout(Stdio::null())
            .spawn()
            .expect("echo");
        let ping = h
            .command(0, &bus_pingpong)
            .args(["ping", run_id, "4", "4", &ticks.to_string()])
            .output()
            .expect("ping");
        let _ = echo.wait();
        for mut b in bridges {
            let _ = b.wait();
        }
        serde_json::from_slice(&ping.stdout).unwrap_or(Value::Null)
    };
    let bare_local = bus("bhbusl", 0, false);
    let bare_bridged = bus("bhbusb", 1, true);
    let chain_p50 = |i: usize| f(&chains[i]["chain_us"]["p50"]);
    let (local_p50, bridged_p50) = (chain_p50(0), chain_p50(1));
    let (one, all) = (remote[0], remote[1]);
    // Raw zenoh over the same veth, a sample of a measurement's size.
    let mut pong = h
        .command(1, &pingpong)
        .args(["pong", "tcp/10.213.1.2:7448"])
        .stdout(Stdio::null())
        .spawn()
        .expect("pong");
    std::thread::sleep(Duration::from_millis(500));
    let ping = h
        .command(0, &pingpong)
        .args(["ping", "tcp/10.213.1.2:7448", &ticks.to_string(), "120"])
        .output()
        .expect("ping");
    let _ = pong.kill();
    let _ = pong.wait();
    let raw: Value = serde_json::from_slice(&ping.stdout).unwrap_or(Value::Null);
    std::fs::remove_dir_all(&dir).ok();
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

fn main() {
    let o = parse();
    let want = |k: u32| o.only.is_empty() || o.only.contains(&k);
    let machine = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|c| {
            c.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_default();
    let cpus = std::thread::available_parallelism().map_or(0, |n| n.get());
    println!(
        "bess-hil benchmarks on {cpus} × {machine}{}",
        if o.quick { " (quick)" } else { "" }
    );
    let mut results = json!({"machine": machine, "cpus": cpus, "quick": o.quick});
    if want(1) {
        results["ipc_chain"] = ipc_chain(&o);
    }
    if want(2) {
        results["plant_loop"] = plant_loop(&o);
    }
    if want(3) {
        results["recorder"] = recorder(&o);
    }
    if want(4) {
        results["lockstep"] = lockstep(&o);
    }
    if want(5) {
        results["scale"] = scale(&o);
    }
    if want(6) {
        results["live_view"] = live_view(&o);
    }
    if want(7) {
        results["multi_host"] = multi_host(&o);
    }
    if let Some(dir) = o.out.parent() {
        let _ = std::fs::create_dir_all(dir);
    }
    std::fs::write(
        &o.out,
        serde_json::to_string_pretty(&results).unwrap_or_default(),
    )
    .expect("write results");
    println!("results written to {}", o.out.display());
}
