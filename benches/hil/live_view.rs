//! Benchmark 6: the plant loop of benchmark 2 without and with the live view
//! (and a connected WebSocket client), each against its own same-run bare loop.

use crate::common::{f, ratio, Opts};
use crate::plant_loop::plant_beside_bare_loop;
use serde_json::{json, Value};

/// 6. The live view off, on, and on with a client.
pub fn live_view(o: &Opts) -> Value {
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
