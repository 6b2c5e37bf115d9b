//! Benchmark 5: the highest plant rate at which 16, 32 and 64 agents keep a
//! miss rate within 1.5× of the bare loop's.

use crate::common::{f, run, sleep_baseline, Opts};
use serde_json::{json, Value};

/// Benchmark 5: the highest rate at which N agents keep a miss rate within 1.5× of
/// the bare loop's (+2 ticks of counting noise) over the same duration.
pub fn scale(o: &Opts) -> Value {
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
