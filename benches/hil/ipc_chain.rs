//! Benchmark 1: the plant→agent→plant chain of a lockstep run vs a raw iceoryx2
//! ping-pong with the same fan-out and placement.

use crate::common::{f, hil, ratio, read, run, tmp, Opts};
use serde_json::{json, Value};

/// 1. The lockstep chain vs raw ping-pong, same core and across cores.
pub fn ipc_chain(o: &Opts) -> Value {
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
