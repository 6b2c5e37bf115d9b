//! Benchmark 3: the recorder under synthetic load at rising rates vs a raw
//! `mcap` writer of the same messages.

use crate::common::{f, hil, ratio, read, recorder_bin, scenario, tmp, Opts};
use serde_json::{json, Value};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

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
pub fn recorder(o: &Opts) -> Value {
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
        bess_run::process::sys::signal(rec.id(), bess_run::process::sys::SIGTERM);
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
