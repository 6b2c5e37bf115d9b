//! Benchmark 4: lockstep throughput for 4 to 64 agents vs the in-process `sim`
//! and a raw ping-pong round to as many peers.

use crate::common::{f, hil, read, run, scenario, tmp, Opts};
use serde_json::{json, Value};
use std::path::Path;
use std::time::Instant;

/// 4. Lockstep ticks/s vs in-process sim ticks/s, same scenario and ticks.
pub fn lockstep(o: &Opts) -> Value {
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
