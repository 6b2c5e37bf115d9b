//! Benchmark 2: the 12-agent plant loop at 1 kHz vs a bare loop run at the same
//! time; and the run beside a bare loop that benchmark 6 shares.

use crate::common::{f, ratio, read, sleep_baseline, tmp, Opts};
use crate::HIL;
use serde_json::{json, Value};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

/// 2. The 12-agent plant loop vs a bare loop running at the same time.
pub fn plant_loop(o: &Opts) -> Value {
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
pub fn plant_beside_bare_loop(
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
