//! Soft-real-time timing tests on this 2-core VM. Absolute times drift here (the host
//! stalls the guest for 10–250 ms dozens of times a minute), so every bound is
//! relative to a bare `clock_nanosleep` loop measured in the same test, with
//! generous margins; each test prints its figures. The tests of this file run one
//! at a time (they would otherwise load the two cores for each other).

mod common;

use common::{bess_hil, text, Scratch};
use serde_json::Value;
use std::path::Path;

fn json(path: &Path) -> Value {
    let s = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&s).expect("valid JSON")
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

/// The bare loop at 1 kHz for `seconds`, as `bess-hil baseline sleep` measures it.
fn bare_loop(dir: &Path, seconds: u32) -> Value {
    let out = dir.join("baseline.json");
    let o = bess_hil(&[
        "baseline",
        "sleep",
        "--rate-hz",
        "1000",
        "--seconds",
        &seconds.to_string(),
        "--json",
        out.to_str().unwrap_or(""),
    ]);
    assert!(o.status.success(), "{}", text(&o.stderr));
    print!("{}", text(&o.stdout));
    json(&out)
}

/// A 10 s realtime run at 1 kHz against the bare loop measured at the same time:
/// a host stall hits both (measured one after the other, a noisy stretch during
/// the run alone once gave the run 3.7 % misses against the bare loop's 0.13 %).
fn realtime_against_the_bare_loop(scenario: &str, tag: &str) {
    let _serial = common::machine::alone();
    let dir = Scratch::new(tag);
    std::fs::create_dir_all(&dir).expect("dir");
    let (base, o) = std::thread::scope(|s| {
        let bare = s.spawn(|| bare_loop(&dir, 10));
        let o = bess_hil(&[
            "run",
            scenario,
            "--ticks",
            "10000",
            "--run-id",
            tag,
            "--out",
            dir.to_str().unwrap_or(""),
        ]);
        (bare.join().expect("the bare loop"), o)
    });
    let stdout = text(&o.stdout);
    assert!(o.status.success(), "{stdout}{}", text(&o.stderr));
    let r = json(&dir.join("report.json"));
    let t = &r["timing"];
    let s = &r["schedulability"];
    let (base_p99, base_miss) = (f(&base["lateness"]["p99"]), f(&base["miss_rate"]));
    let (p99, misses, ticks) = (
        f(&t["lateness_p99_us"]),
        f(&t["deadline_misses"]),
        f(&t["ticks"]),
    );
    let miss = misses / ticks;
    println!(
        "{scenario}: plant p99 lateness {p99:.1} µs vs bare loop {base_p99:.1} µs ({:.2}×); \
         miss rate {:.3} % vs {:.3} %; chain p99 {:.1} µs; agent compute p99.9 {:.1} µs; \
         recorder lag max {:.1} µs",
        p99 / base_p99,
        100.0 * miss,
        100.0 * base_miss,
        f(&s["chain_us"]["p99"]),
        f(&s["agent_compute_p999_us"]),
        f(&s["recorder_lag_us"]["max"]),
    );
    assert_eq!(t["ticks"], 10_000, "completes every tick");
    assert_eq!(r["recording"]["lost"], 0, "zero lost samples");
    assert_eq!(s["ticks"], 10_000, "every tick in the log");
    // Bounds relative to the machine's own bare loop, with margin for what the
    // plant adds (waking the agents, integrating, publishing) and for stalls.
    assert!(
        p99 <= 8.0 * base_p99 + 1_000.0,
        "p99 lateness {p99} µs vs bare loop {base_p99} µs"
    );
    assert!(
        miss <= 10.0 * base_miss + 0.01,
        "miss rate {miss} vs bare loop {base_miss}"
    );
    common::assert_funnel_held_json(&r);
}

#[test]
fn realtime_4_agents_and_recorder_at_1khz_against_a_bare_loop() {
    realtime_against_the_bare_loop("default", "tim4");
}

#[test]
fn realtime_12_agents_and_recorder_at_1khz_against_a_bare_loop() {
    realtime_against_the_bare_loop("case4-12-bess", "tim12");
}

/// The plant's per-tick deadlines and lateness, from its recorded ticks.
fn plant_ticks(dir: &Path) -> Vec<(u64, f64, u64, u64, u64)> {
    let (log, _) = bess_hil::replay::load(&[dir.join("run.mcap")]).expect("log");
    bess_recorder::messages::<bess_bus::PlantTickMsg>(&log, bess_bus::Channel::PlantTick)
        .expect("ticks")
        .iter()
        .map(|t| {
            (
                t.header.tick,
                t.header.sim_time,
                t.deadline_ns,
                t.lateness_ns,
                t.overrun_periods,
            )
        })
        .collect()
}

#[test]
fn a_plant_compute_spike_is_recorded_and_both_overrun_policies_keep_plant_time() {
    let _serial = common::machine::alone();
    // fault-plant-spike: 5000 ticks at 1 kHz, the plant busy for 50 ms at tick 2000.
    let v = common::load("fault-plant-spike");
    let step = v.scenario.time.step;
    let period = 1_000_000u64;
    for policy in ["skip", "catch-up"] {
        let dir = Scratch::new(&format!("spike-{policy}"));
        let o = bess_hil(&[
            "run",
            "fault-plant-spike",
            "--policy",
            policy,
            "--run-id",
            &format!("spike{}", policy.len()),
            "--out",
            dir.to_str().unwrap_or(""),
        ]);
        assert!(o.status.success(), "{}", text(&o.stderr));
        let r = json(&dir.join("report.json"));
        let log = r["timing"]["overrun_log"].as_array().expect("overrun log");
        let spike = log
            .iter()
            .find(|e| e[0] == 2000)
            .unwrap_or_else(|| panic!("{policy}: the spike's overrun is recorded: {log:?}"));
        let periods = spike[1].as_u64().unwrap_or(0);
        let ticks = plant_ticks(&dir);
        // The spike is 50 periods; a host stall may add to it. The most a stall
        // added in this run is its largest overrun away from the spike (ticks
        // 1990–2100 are the spike's own, catch-up's drain included), and under
        // catch-up a backlog from just before carries into it.
        let stalls = ticks
            .iter()
            .filter(|t| !(1990..2100).contains(&t.0))
            .map(|t| t.4)
            .max()
            .unwrap_or(0);
        let carried = ticks.get(1999).map_or(0, |t| t.4);
        let most = 50 + carried + stalls + 5;
        assert!(
            (45..=most).contains(&periods),
            "{policy}: {periods} periods late (allowed 45–{most}: 50 + {carried} carried + {stalls} of the run's worst stall + 5)"
        );
        println!("{policy}: spike {periods} periods late (allowed 45–{most})");

        // Plant time: every tick once, in order, at its own sim time.
        assert_eq!(ticks.len(), 5000);
        for (k, t) in ticks.iter().enumerate() {
            assert_eq!(t.0, k as u64);
            assert_eq!(t.1.to_bits(), (k as f64 * step).to_bits(), "tick {k}");
        }
        // The schedule: deadlines on the period grid. catch-up keeps every grid
        // point (the late ticks run back to back, each recorded as an overrun);
        // skip jumps over the missed ones once and is back on time at once.
        let steps: Vec<u64> = ticks.windows(2).map(|w| w[1].2 - w[0].2).collect();
        assert!(
            steps.iter().all(|d| d % period == 0),
            "{policy}: off the grid"
        );
        let after: Vec<u64> = ticks[2001..2041].iter().map(|t| t.4).collect();
        match policy {
            "catch-up" => {
                assert!(
                    steps.iter().all(|&d| d == period),
                    "catch-up skips no deadline"
                );
                // Back-to-back late ticks, each no later than the one before
                // (whole periods, so a step may stay level), except where the host
                // stalled the plant meanwhile (a stall adds its length: seen 35 →
                // 37 periods on a noisy day); and the backlog drains.
                assert!(after[..30].iter().all(|&p| p > 0), "catch-up: {after:?}");
                let rises = after.windows(2).take(29).filter(|w| w[1] > w[0]).count();
                let falls = after.windows(2).take(29).filter(|w| w[1] < w[0]).count();
                assert!(
                    rises <= 3 && falls >= 10,
                    "catch-up drains: {falls} of 29 steps fall, {rises} rise: {after:?}"
                );
            }
            _ => {
                assert!(
                    steps[2000] >= 45 * period,
                    "skip moves the deadline past the stall: {}",
                    steps[2000]
                );
                // Back on time at once: no run of late ticks follows the jump
                // (catch-up's is 45 long), and no more late ticks in the 40 after
                // it than this run has elsewhere (host stalls make some ticks late
                // anyway: from 0.3 % to 25 % of them on this VM, by the day).
                let elsewhere: Vec<u64> = ticks[..2000]
                    .iter()
                    .chain(&ticks[2041..])
                    .map(|t| t.4)
                    .collect();
                let leading_late = after.iter().take_while(|&&p| p > 0).count();
                let longest_elsewhere = elsewhere
                    .iter()
                    .fold((0, 0), |(run, longest), &p| {
                        let run = if p > 0 { run + 1 } else { 0 };
                        (run, usize::max(longest, run))
                    })
                    .1;
                assert!(
                    leading_late <= 3 + longest_elsewhere,
                    "skip is back on time: {leading_late} late in a row after the jump, {longest_elsewhere} at most elsewhere: {after:?}"
                );
                let late_after = after.iter().filter(|&&p| p > 0).count();
                let rate =
                    elsewhere.iter().filter(|&&p| p > 0).count() as f64 / elsewhere.len() as f64;
                let allowed = 3 + (2.0 * rate * after.len() as f64).ceil() as usize;
                assert!(
                    late_after <= allowed,
                    "skip: {late_after} of the 40 ticks after the jump late, {allowed} allowed at this run's rate {rate:.3}: {after:?}"
                );
            }
        }
        // The schedulability report of the log gates on thresholds (exit code 6).
        let mcap = dir.join("run.mcap");
        let gate = |flag: &str, value: &str| {
            bess_hil(&["timing", mcap.to_str().unwrap_or(""), flag, value])
                .status
                .code()
        };
        assert_eq!(gate("--max-miss-rate", "0"), Some(6), "the spike is a miss");
        assert_eq!(gate("--max-miss-rate", "0.5"), Some(0));
        assert_eq!(gate("--max-p99-lateness-us", "0.001"), Some(6));
        println!(
            "{policy}: spike recorded {periods} periods late at tick 2000; the next 40 ticks had {} overruns; {} overruns in all",
            after.iter().filter(|&&p| p > 0).count(),
            log.len()
        );
    }
}
