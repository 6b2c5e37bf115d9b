//! The offline tools on a real recorded run: a realtime 1 kHz run of `default`
//! recorded in segments by the real `bess-recorder`, then read back as one run,
//! re-executed bit for bit (and a corrupted copy caught at the right place),
//! exported to CSV and parsed back exactly, and played back onto iceoryx2.

mod common;

use bess_bus::{Channel, MeasurementMsg, Namespace, SetpointMsg};
use bess_recorder::{decode_with_schema, Value};
use common::{bess_hil, text, Scratch};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

fn segments(dir: &Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .expect("run dir")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|f| f.extension().is_some_and(|x| x == "mcap"))
        .collect();
    files.sort();
    files
}

/// Parses a CSV cell back into the recorded value's type and compares exactly.
fn same_cell(cell: &str, v: &Value, what: &str) {
    match v {
        Value::Int(i) => assert_eq!(cell.parse::<u64>().ok(), Some(*i), "{what}"),
        Value::Float(x) => {
            let y: f64 = cell.parse().unwrap_or_else(|_| panic!("{what}: {cell:?}"));
            assert!(
                y.to_bits() == x.to_bits() || (x.is_nan() && y.is_nan()),
                "{what}: {cell} vs {x:?}"
            );
        }
        _ => panic!("{what}: not a leaf"),
    }
}

fn leaves(v: &Value, out: &mut Vec<Value>) {
    match v {
        Value::Record(f) => f.iter().for_each(|(_, v)| leaves(v, out)),
        Value::List(l) => l.iter().for_each(|v| leaves(v, out)),
        leaf => out.push(leaf.clone()),
    }
}

#[test]
fn a_segmented_realtime_run_replays_verifies_exports_and_plays() {
    let dir = Scratch::new("replay");
    let out = bess_hil(&[
        "run",
        "default",
        "--run-id",
        "rtseg",
        "--segment-s",
        "6",
        "--out",
        dir.to_str().unwrap_or(""),
    ]);
    println!("{}", text(&out.stdout));
    assert!(out.status.success(), "{}", text(&out.stderr));

    // 20 s in 6 s segments: 4 files, each a complete MCAP file.
    let files = segments(&dir);
    assert!((3..=5).contains(&files.len()), "{files:?}");
    let live: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).expect("report"))
            .expect("json");
    assert_eq!(live["recording"]["lost"], 0, "nominal load: nothing lost");
    assert_eq!(
        live["recording"]["files"].as_array().map(Vec::len),
        Some(files.len())
    );

    // Read as one run: the report from the log equals the live one on the claims
    // (the plant's ticks say which setpoint was in force, late or not).
    let (log, read) = bess_hil::replay::load(&[dir.to_path_buf()]).expect("the run's segments");
    assert_eq!(read, files);
    assert!(log.complete);
    let replayed = bess_hil::replay::report(&log, &files).expect("replay report");
    let replayed = serde_json::to_value(&replayed).expect("json");
    for key in [
        "estimators",
        "supply_demand",
        "depletion",
        "non_finite_values",
    ] {
        assert_eq!(replayed[key], live[key], "{key}");
    }
    assert_eq!(
        replayed["timing"]["overruns"], live["timing"]["overruns"],
        "timing from the recorded plant ticks"
    );
    assert_eq!(replayed["recording"]["lost"], 0);
    let measurements = log
        .messages
        .iter()
        .filter(|m| m.topic == "bess/measurement/1")
        .count();
    assert_eq!(
        measurements, 20_001,
        "every measurement across the segments"
    );

    // verify: every agent step re-executed, bit for bit.
    let v = bess_hil::replay::verify::verify(&log).expect("verify");
    println!(
        "verify: {} identical, {} unverifiable",
        v.identical, v.unverifiable
    );
    assert_eq!(v.divergence, None);
    assert!(v.identical > 4 * 19_000, "{v:?}");
    assert_eq!(v.unverifiable, 0);
    assert_eq!(v.partial(), None, "every battery up to the last tick: {v}");

    // A copy with one recorded setpoint off by one ulp: found at that very step.
    let mut bad = log.clone();
    let (index, original) = bad
        .messages
        .iter()
        .enumerate()
        .filter(|(_, m)| m.topic == "bess/setpoint")
        .map(|(i, m)| {
            (
                i,
                cdr::deserialize::<SetpointMsg>(&m.data).expect("setpoint"),
            )
        })
        .find(|(_, s)| s.ready == 0 && s.header.sender == 2 && s.header.tick >= 10_000)
        .expect("a setpoint of agent 2 after tick 10 000");
    let mut changed = original;
    changed.power = f64::from_bits(original.power.to_bits() + 1);
    bad.messages[index].data = bess_recorder::encode(&changed).expect("encode");
    let copy = dir.join("corrupt.mcap.bad");
    bad.write_to(&copy).expect("write the copy");
    let out = bess_hil(&["replay", "verify", copy.to_str().unwrap_or("")]);
    let err = text(&out.stderr);
    assert!(!out.status.success(), "a divergence must fail the command");
    let expected = format!(
        "tick {}, agent 2, setpoint power: recorded {:?}",
        original.header.tick, changed.power
    );
    assert!(err.contains(&expected), "{err}\nexpected: {expected}");

    // A copy cut in half verifies identical as far as it goes, and says it is
    // partial (exit 7) instead of claiming the run.
    let mut half = log.clone();
    half.messages.truncate(log.messages.len() / 2);
    let copy = dir.join("half.mcap.cut");
    half.write_to(&copy).expect("write the copy");
    let out = bess_hil(&["replay", "verify", copy.to_str().unwrap_or("")]);
    let (stdout, err) = (text(&out.stdout), text(&out.stderr));
    assert_eq!(out.status.code(), Some(7), "{stdout}{err}");
    assert!(stdout.contains("battery 4: "), "{stdout}");
    assert!(
        err.contains("partial: ") && err.contains("the verified steps end at tick"),
        "{err}"
    );

    // export --csv: one file per channel; every cell parses back to the exact value.
    let csv = dir.join("csv");
    let out = bess_hil(&[
        "replay",
        "export",
        dir.to_str().unwrap_or(""),
        "--csv",
        csv.to_str().unwrap_or(""),
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    for (topic, channel) in &log.channels {
        let name = bess_hil::replay::export::csv_name(topic);
        let body = std::fs::read_to_string(csv.join(&name)).expect(&name);
        let mut rows = body.lines();
        let header: Vec<&str> = rows.next().expect("header").split(',').collect();
        assert_eq!(&header[..3], ["log_time_ns", "publish_time_ns", "sequence"]);
        let fields =
            bess_bus::schema::fields_of(&channel.schema_name).expect("a known message type");
        let recorded: Vec<_> = log.messages.iter().filter(|m| &m.topic == topic).collect();
        let mut n = 0;
        for (row, m) in rows.zip(&recorded) {
            let cells: Vec<&str> = row.split(',').collect();
            assert_eq!(cells.len(), header.len(), "{name}: {row}");
            assert_eq!(cells[0].parse::<u64>().ok(), Some(m.log_time));
            assert_eq!(cells[2].parse::<u32>().ok(), Some(m.sequence));
            let mut values = Vec::new();
            leaves(
                &decode_with_schema(&m.data, &fields).expect("decode"),
                &mut values,
            );
            assert_eq!(values.len(), cells.len() - 3, "{name}");
            for (j, v) in values.iter().enumerate() {
                same_cell(cells[j + 3], v, &format!("{name} {}", header[j + 3]));
            }
            n += 1;
        }
        assert_eq!(n, recorded.len(), "{name}: one row per message");
    }

    // play: republished at 10× onto iceoryx2; a subscriber in this process gets
    // every measurement of battery 1, in about a tenth of the recorded time.
    let v = bess_hil::replay::scenario_of(&log).expect("scenario");
    let ns = Namespace::of_run("playt", &v).expect("namespace");
    let node = ns.node("test_listener").expect("node");
    let sub = ns
        .subscriber::<MeasurementMsg, _>(&node, Channel::Measurement(1))
        .expect("subscriber");
    let setpoints = ns
        .subscriber::<SetpointMsg, _>(&node, Channel::Setpoint)
        .expect("subscriber");
    let mut player = std::process::Command::new(env!("CARGO_BIN_EXE_bess-hil"))
        .args([
            "replay",
            "play",
            "--speed",
            "10",
            "--run-id",
            "playt",
            "--lead-in-s",
            "0.5",
        ])
        .arg(&*dir)
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("start play");
    let (mut got, mut got_setpoints) = (0usize, 0usize);
    let (mut first, mut last) = (None, None);
    let started = Instant::now();
    loop {
        while let Ok(Some(s)) = sub.receive() {
            got += 1;
            first.get_or_insert(Instant::now());
            last = Some(Instant::now());
            assert_eq!(s.payload().header.seq as usize, got, "in order, none lost");
        }
        while let Ok(Some(_)) = setpoints.receive() {
            got_setpoints += 1;
        }
        if player.try_wait().ok().flatten().is_some() || started.elapsed() > Duration::from_secs(60)
        {
            break;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    let status = player.wait().expect("play ends");
    assert!(status.success());
    while let Ok(Some(_)) = sub.receive() {
        got += 1;
    }
    assert_eq!(got, measurements);
    let recorded_setpoints = log
        .messages
        .iter()
        .filter(|m| m.topic == "bess/setpoint")
        .count();
    assert!(
        got_setpoints + 10 >= recorded_setpoints,
        "{got_setpoints} of {recorded_setpoints}"
    );
    let span = last.zip(first).map_or(0.0, |(l, f)| (l - f).as_secs_f64());
    println!("play at 10×: {got} measurements over {span:.2} s (recorded over ~20 s)");
    assert!((1.0..6.0).contains(&span), "{span} s at 10× of a 20 s run");
    drop((sub, setpoints, node));
    bess_bus::remove_namespace_files("playt");

    // The figures, drawn from the same log.
    let figs = dir.join("figures");
    let out = bess_hil(&[
        "replay",
        "plot",
        dir.to_str().unwrap_or(""),
        "--out",
        figs.to_str().unwrap_or(""),
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    for name in bess_hil::replay::plot::FIGURES {
        for ext in ["png", "svg"] {
            let f = figs.join(format!("{name}.{ext}"));
            let len = std::fs::metadata(&f).map_or(0, |m| m.len());
            assert!(len > 10_000, "{}: {len} bytes", f.display());
        }
    }
}
