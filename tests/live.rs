//! The live observer (`bess-live`) on real runs: real processes, real iceoryx2
//! shared memory, a real WebSocket, and a client of another implementation
//! (`@foxglove/ws-protocol` under Node.js, `tests/live/client.mjs`) that
//! decodes every message with the schemas the server advertised. What it saw is
//! checked against the run's MCAP log, byte for byte.

mod common;

use bess_bus::{Channel, MeasurementMsg, SetpointMsg};
use bess_recorder::Log;
use common::procs::{address_after, spawn_lines, wait_exit, Reaped};
use common::Scratch;
use serde_json::Value;
use std::collections::{BTreeMap, HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

/// The client's folder, with its npm dependencies installed from the lock file.
fn client_dir() -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/live");
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        if !dir.join("node_modules").exists() {
            let ok = Command::new("npm")
                .args(["ci", "--no-audit", "--no-fund"])
                .current_dir(&dir)
                .status()
                .is_ok_and(|s| s.success());
            assert!(
                ok,
                "npm ci in {} failed (Node.js and npm are needed)",
                dir.display()
            );
        }
    });
    dir
}

fn read_json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// A realtime 1 kHz run with a process fault, watched from its first tick by
/// `--live` and by the independent client: every channel is advertised with the
/// log's schema, every message the client got is byte-identical to one in the
/// log and decodes (with the advertised schema) to the logged field values, the
/// downsampled channels keep to 50 Hz per series, the rare channels arrive
/// whole, and the observer saw every sample the run sent.
#[test]
fn an_independent_foxglove_client_sees_the_logged_samples() {
    let _one = common::machine::alone();
    let dir = client_dir();
    let out = Scratch::new("live-client");
    let run_id = format!("liveclient{}", std::process::id());
    let (mut run, lines) = spawn_lines(
        Command::new(env!("CARGO_BIN_EXE_bess-hil"))
            .args(["run", "fault-kill-restart", "--ticks", "12000"])
            .args(["--live", "127.0.0.1:0", "--run-id", &run_id])
            .arg("--out")
            .arg(&*out),
    );
    let ws = address_after(&lines, "ws://");
    let dashboard = address_after(&lines, "http://");
    let client_out = out.join("client.json");
    let mut client = Reaped(
        Command::new("node")
            .arg(dir.join("client.mjs"))
            .arg(format!("ws://{ws}"))
            .arg(&client_out)
            .arg("90")
            .spawn()
            .expect("node runs"),
    );
    // The dashboard is served by the same process, and knows the WebSocket port.
    let config = http_get(&dashboard, "/config.json");
    let port: u16 = ws
        .rsplit(':')
        .next()
        .and_then(|p| p.parse().ok())
        .expect("port");
    let config: Value = serde_json::from_str(&config).expect("config.json");
    assert_eq!(config["ws_port"], port);

    let status = wait_exit(&mut run, Duration::from_secs(120));
    assert!(status.success(), "the run failed: {status}");
    assert!(wait_exit(&mut client, Duration::from_secs(100)).success());

    let seen = read_json(&client_out);
    assert_eq!(
        seen["reason"], "closed",
        "the server ends the session when the run ends"
    );
    let topics = seen["topics"].as_object().expect("topics");
    let log = Log::read_file(&out.join("run.mcap")).expect("log");
    let stats = read_json(&out.join("live.json"));
    let v = common::load("fault-kill-restart");

    // Every logged channel is advertised, with the log's schema and encoding.
    for c in Channel::logged(&v) {
        let topic = c.topic();
        let ours = &log.channels[&topic];
        let theirs = topics
            .get(&topic)
            .unwrap_or_else(|| panic!("{topic} not advertised"));
        assert_eq!(theirs["schemaName"], ours.schema_name.as_str(), "{topic}");
        assert_eq!(
            theirs["schemaEncoding"],
            ours.schema_encoding.as_str(),
            "{topic}"
        );
        assert_eq!(
            theirs["encoding"],
            ours.message_encoding.as_str(),
            "{topic}"
        );
        let schema = String::from_utf8_lossy(&ours.schema_data);
        assert_eq!(theirs["schema"], schema.as_ref(), "{topic}");
    }
    // And nothing else but the observer's own channels.
    for topic in topics.keys() {
        let c = Channel::parse(topic).unwrap_or_else(|| panic!("{topic} is not a channel"));
        assert!(
            c.is_logged() || matches!(c, Channel::LiveStats | Channel::LiveFunnels),
            "{topic}"
        );
    }

    // Byte for byte: every message the client got is one the recorder logged.
    let mut logged: HashMap<&str, HashSet<String>> = HashMap::new();
    for m in &log.messages {
        logged.entry(&m.topic).or_default().insert(hex(&m.data));
    }
    let mut received: BTreeMap<String, usize> = BTreeMap::new();
    for (topic, t) in topics {
        if !Channel::parse(topic).is_some_and(|c| c.is_logged()) {
            continue;
        }
        assert_eq!(t["undecodable"], 0, "{topic}: the client could not decode");
        let msgs = t["messages"].as_array().expect("messages");
        for m in msgs {
            let h = m["hex"].as_str().expect("hex");
            assert!(
                logged.get(topic.as_str()).is_some_and(|s| s.contains(h)),
                "{topic}: a live message that is not in the log (seq {})",
                m["seq"]
            );
        }
        received.insert(topic.clone(), msgs.len());
    }
    println!("client received per channel: {received:?}");

    // Field values, decoded by the client with the advertised schema, against the
    // log decoded here.
    let measurements = common::measurements_of(&log, 2);
    let mut checked = 0;
    for m in topics["bess/measurement/2"]["messages"]
        .as_array()
        .expect("array")
    {
        let tick = m["tick"].as_u64().expect("tick");
        let logged: &MeasurementMsg = &measurements[&tick];
        assert_eq!(m["sender"], 0);
        assert_eq!(m["soc"].as_f64(), Some(logged.soc), "tick {tick}");
        assert_eq!(m["load"].as_f64(), Some(logged.load), "tick {tick}");
        checked += 1;
    }
    // (sender, seq, tick): a restarted agent counts its sequence from 0 again.
    let setpoints: HashMap<(u32, u64, u64), SetpointMsg> =
        bess_recorder::messages::<SetpointMsg>(&log, Channel::Setpoint)
            .expect("setpoints")
            .into_iter()
            .map(|s| ((s.header.sender, s.header.seq, s.header.tick), s))
            .collect();
    for m in topics["bess/setpoint"]["messages"]
        .as_array()
        .expect("array")
    {
        let key = (
            m["sender"].as_u64().expect("sender") as u32,
            m["seq"].as_u64().expect("seq"),
            m["tick"].as_u64().expect("tick"),
        );
        assert_eq!(m["power"].as_f64(), Some(setpoints[&key].power), "{key:?}");
        checked += 1;
    }
    assert!(checked > 200, "only {checked} values checked");

    // Downsampling: at most 50 per second per series, and not much fewer while
    // the client was connected (the run sends 1 000 a second per series). The
    // seconds are the senders' (their send stamps, the clock the observer thins
    // by), not the run's ticks: after a host stall the plant's ticks fall behind
    // the wall clock (CI once saw 52 per tick-second).
    for topic in ["bess/measurement/1", "bess/plant_tick"] {
        let stamps: Vec<f64> = topics[topic]["messages"]
            .as_array()
            .expect("array")
            .iter()
            .map(|m| m["send_stamp_ns"].as_f64().expect("send_stamp_ns"))
            .collect();
        let span_s = (stamps.last().expect("some") - stamps[0]) / 1e9;
        let rate = (stamps.len() - 1) as f64 / span_s;
        println!(
            "{topic}: {} messages over {span_s:.2} s of the senders' clock: {rate:.1} per s",
            stamps.len()
        );
        assert!(span_s > 5.0, "{topic}: the client saw only {span_s} s");
        assert!(
            (35.0..=51.0).contains(&rate),
            "{topic}: {rate} per s, not ≈ 50"
        );
    }

    // The rare channels arrive whole: every sample the log holds of a tick later
    // than the first tick the client saw on that channel (by bytes: a restarted
    // agent counts its sequence from 0 again).
    for c in [Channel::AgentEvent, Channel::Supervision] {
        let topic = c.topic();
        let msgs = topics[&topic]["messages"].as_array().expect("array");
        let got: HashSet<&str> = msgs.iter().filter_map(|m| m["hex"].as_str()).collect();
        let Some(first) = msgs
            .iter()
            .filter_map(|m| m["tick"].as_u64())
            .filter(|&t| t > 0)
            .min()
        else {
            continue;
        };
        let later: Vec<String> = log
            .messages
            .iter()
            .filter(|m| m.topic == topic && tick_of(&m.data) > first)
            .map(|m| hex(&m.data))
            .collect();
        let missed = later.iter().filter(|h| !got.contains(h.as_str())).count();
        println!(
            "{topic}: {} logged after tick {first}, {missed} of them missed by the client",
            later.len()
        );
        assert_eq!(missed, 0, "{topic}: the client missed samples");
    }
    // The fault's supervision notices happen mid-run, after the client connected.
    assert!(
        topics["bess/supervision"]["messages"]
            .as_array()
            .is_some_and(|m| !m.is_empty()),
        "the kill and restart were not seen live"
    );

    // The observer's account: it saw every sample of the run (none lost), and
    // what it received is what it forwarded plus what it left out.
    let chans = stats["channels"].as_object().expect("channels");
    for (topic, t) in chans {
        let n = |k: &str| t[k].as_u64().expect("count");
        assert_eq!(n("received"), n("forwarded") + n("downsampled"), "{topic}");
        assert_eq!(n("lost"), 0, "{topic}: the observer lost samples");
        let in_log = log.messages.iter().filter(|m| &m.topic == topic).count() as u64;
        if topic != &Channel::RecorderStatus.topic() {
            assert_eq!(n("received"), in_log, "{topic}: observer vs log");
        }
    }
    assert_eq!(stats["rate_hz"], 50.0);
    // The plant's misses are counted over every tick, not over the forwarded ones.
    let ticks: Vec<bess_bus::PlantTickMsg> =
        bess_recorder::messages(&log, Channel::PlantTick).expect("plant ticks");
    let missed = ticks.iter().filter(|t| t.overrun_periods > 0).count() as u64;
    assert_eq!(stats["plant"]["ticks_total"], ticks.len() as u64);
    assert_eq!(stats["plant"]["missed_total"], missed);
    println!(
        "plant: {} ticks, {missed} missed deadlines, as the observer counted them",
        ticks.len()
    );
    let last_stats = topics[&Channel::LiveStats.topic()]["messages"]
        .as_array()
        .and_then(|m| m.last())
        .expect("live stats published");
    assert!(last_stats["json"]["channels"]["bess/setpoint"]["received"].as_u64() > Some(0));
    // Every edge's funnel ratio, judged by the observer over every tick while the
    // run went, is the one the run report computed afterwards from the log.
    let report = read_json(&out.join("report.json"));
    let funnels = &stats["funnels"];
    assert_eq!(funnels["ticks_total"], report["ticks"], "{funnels}");
    assert_eq!(
        funnels["first_tick"], 0,
        "started with the run, it saw tick 0"
    );
    let late = funnels["late_total"].as_u64().expect("late_total");
    let published = topics[&Channel::LiveFunnels.topic()]["messages"]
        .as_array()
        .expect("funnel samples published");
    assert!(published.len() > 50, "{} funnel samples", published.len());
    let mut edges = 0;
    for est in report["estimators"].as_array().expect("estimators") {
        let k = match est["estimator"].as_str() {
            Some("power") => 0,
            Some("soc") => 1,
            other => panic!("estimator {other:?}"),
        };
        for e in est["edges"].as_array().expect("edges") {
            let key = format!("{}-{}", e["edge"][0], e["edge"][1]);
            let theirs = e["funnel_ratio_max"].as_f64().expect("report ratio");
            let ours = funnels["ratio_max"][&key][k].as_f64().expect("live ratio");
            // With a late sample the observer judged a tick without it: then only
            // its being a funnel ratio like the report's is checked.
            if late == 0 {
                assert_eq!(ours, theirs, "edge {key}, estimator {k}");
            }
            assert!(ours < 1.0 && theirs < 1.0, "edge {key}: {ours} / {theirs}");
            // What the client saw (from whenever it connected) is part of it.
            let seen = published
                .iter()
                .filter_map(|m| m["json"]["ratio_max"][&key][k].as_f64())
                .fold(0.0, f64::max);
            assert!(
                seen > 0.0 && seen <= ours,
                "edge {key}: client {seen}, total {ours}"
            );
            edges += 1;
        }
    }
    println!(
        "funnel ratios: {edges} edge-estimator pairs equal to the report's over {} ticks ({late} late samples)",
        funnels["ticks_total"]
    );
    // The run itself lost nothing to the observer.
    let recording = read_json(&out.join("recording.json"));
    assert_eq!(recording["lost"], 0);
    assert!(common::shm_files_of(&run_id).is_empty());
}

/// The header tick of a logged sample (CDR after the 4-byte encapsulation:
/// sender u32 at 0, seq u64 at 8, tick u64 at 16).
fn tick_of(data: &[u8]) -> u64 {
    u64::from_le_bytes(data[4 + 16..4 + 24].try_into().expect("8 bytes"))
}

/// A plain HTTP GET, body only.
fn http_get(addr: &str, path: &str) -> String {
    use std::io::{Read, Write};
    let mut s = std::net::TcpStream::connect(addr).expect("connect");
    write!(s, "GET {path} HTTP/1.1\r\nHost: {addr}\r\n\r\n").expect("send");
    let mut r = String::new();
    s.read_to_string(&mut r).expect("read");
    assert!(r.starts_with("HTTP/1.1 200"), "{r}");
    r.split("\r\n\r\n").nth(1).unwrap_or_default().to_string()
}

/// The observer `--live` started, SIGKILLed mid-run, and a new one attached in
/// its place with `bess-hil live`: the run goes on unaffected (exit 0, nothing
/// lost in its log, funnels held) and says the observer ended, the second one
/// sees the rest of the run and leaves at its end, nothing is left behind, and
/// attaching to the ended run is refused.
#[test]
fn an_observer_killed_mid_run_is_replaced_and_the_run_goes_on() {
    let _one = common::machine::alone();
    let out = Scratch::new("live-attach");
    let run_id = format!("liveattach{}", std::process::id());
    let mut command = Command::new(env!("CARGO_BIN_EXE_bess-hil"));
    command
        .args(["run", "default", "--ticks", "10000", "--run-id", &run_id])
        .args(["--live", "127.0.0.1:0"])
        .arg("--out")
        .arg(&*out)
        .arg("--json")
        .arg(out.join("summary.json"))
        .stderr(Stdio::piped());
    let (mut run, lines) = spawn_lines(&mut command);
    let stderr = run.0.stderr.take().expect("stderr");
    let said = std::thread::spawn(move || {
        let mut text = String::new();
        let _ = std::io::Read::read_to_string(&mut std::io::BufReader::new(stderr), &mut text);
        text
    });
    address_after(&lines, "ws://");
    std::thread::sleep(Duration::from_millis(2000));
    let first = common::pids_of(&run_id, &["bess-live"]);
    assert_eq!(first.len(), 1, "{first:?}");
    assert!(bess_run::process::sys::signal(
        first[0],
        bess_run::process::sys::SIGKILL
    ));
    let second_stats = out.join("second.json");
    let (mut second, second_lines) = spawn_lines(
        Command::new(env!("CARGO_BIN_EXE_bess-hil"))
            // No --scenario: the run's card names it.
            .args(["live", "--run-id", &run_id])
            .args(["--addr", "127.0.0.1:0", "--stats-out"])
            .arg(&second_stats),
    );
    address_after(&second_lines, "ws://");

    let status = wait_exit(&mut run, Duration::from_secs(120));
    assert!(status.success(), "the run failed: {status}");
    let said = said.join().expect("stderr");
    assert!(
        said.contains("bess-live ended (signal 9) during the run"),
        "the run did not say its observer ended:\n{said}"
    );
    // The second observer sees the run's stop and leaves by itself.
    assert!(wait_exit(&mut second, Duration::from_secs(30)).success());
    let stats = read_json(&second_stats);
    let m = &stats["channels"]["bess/measurement/1"];
    let received = m["received"].as_u64().expect("received");
    println!("second observer: {stats}");
    assert!(
        received > 1000,
        "the second observer saw only {received} measurements"
    );
    // It says it came late: funnel restarts before then are unknown to it.
    assert!(stats["funnels"]["first_tick"].as_u64() > Some(0), "{stats}");
    assert_eq!(m["lost"], 0);

    let report = read_json(&out.join("summary.json"));
    common::assert_funnel_held_json(&report);
    let recording = read_json(&out.join("recording.json"));
    assert_eq!(recording["lost"], 0, "the run's log lost samples");
    assert!(
        common::shm_files_of(&run_id).is_empty(),
        "{:?}",
        common::shm_files_of(&run_id)
    );

    // The run is over: attaching now is refused, and creates nothing — by name
    // (its card went with its namespace files) or with the scenario given.
    assert!(!bess_bus::scenario_card(&run_id).exists());
    for args in [
        vec!["live", "--run-id", &run_id],
        vec!["live", "--run-id", &run_id, "--scenario", "default"],
    ] {
        let late = common::bess_hil(&args);
        let err = common::text(&late.stderr);
        assert_eq!(late.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains("no run") && err.contains(&run_id), "{err}");
        assert!(common::shm_files_of(&run_id).is_empty());
    }
}

/// Debian's Chromium, installed if it is missing and we may (CI installs it up
/// front; `cargo test` on a fresh machine as root installs it here).
fn chromium() -> PathBuf {
    let path = PathBuf::from(std::env::var("CHROMIUM").unwrap_or("/usr/bin/chromium".into()));
    if !path.exists() && bess_run::process::sys::is_root() {
        let ok = Command::new("sh")
            .args([
                "-c",
                "apt-get update -qq && apt-get install -y -qq chromium",
            ])
            .status()
            .is_ok_and(|s| s.success());
        assert!(ok, "installing Debian's chromium failed");
    }
    assert!(
        path.exists(),
        "{} is missing: install Debian's chromium (apt-get install chromium) or set CHROMIUM",
        path.display()
    );
    path
}

/// Where the dashboard test keeps its run's output and the screenshot (CI keeps
/// them as artifacts): target/artifacts/live-dashboard/.
fn artifacts() -> PathBuf {
    let dir = Path::new(env!("CARGO_BIN_EXE_bess-hil"))
        .ancestors()
        .nth(2)
        .expect("target dir")
        .join("artifacts/live-dashboard");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("artifacts dir");
    dir
}

/// A real browser on the dashboard of a realtime 1 kHz run with a process
/// fault: the page connects, its SoC and funnel plots fill, the event list shows
/// the scenario's kill when the plant's clock reaches it, and a screenshot is
/// kept under the run's output.
#[test]
fn the_dashboard_shows_the_run_and_its_fault_in_a_real_browser() {
    let _one = common::machine::alone();
    common::ensure_built();
    let dir = client_dir();
    let browser = chromium();
    let out = artifacts();
    let run_id = format!("livedash{}", std::process::id());
    // 24 s at 1 kHz (more on a stalling host: skipped deadlines are not ticks):
    // the page connects, fills its plots, sees the restart at tick 10 000 and is
    // drawn, as a rule while the run still goes.
    let (mut run, lines) = spawn_lines(
        Command::new(env!("CARGO_BIN_EXE_bess-hil"))
            .args(["run", "fault-kill-restart", "--ticks", "24000"])
            .args(["--live", "127.0.0.1:0", "--run-id", &run_id])
            .arg("--out")
            .arg(&out),
    );
    address_after(&lines, "ws://");
    let page = format!("http://{}/", address_after(&lines, "http://"));
    let screenshot = out.join("dashboard.png");
    let seen = Command::new("node")
        .arg(dir.join("browser.mjs"))
        .arg(&page)
        .arg(&screenshot)
        // The kill and the restart as the plant's clock reaches them, and an agent
        // event of the restart's (after the page connected, whenever it did).
        .arg("scenario: kill battery 2|scenario: restart battery 2|FunnelStarted (peer 2)")
        .arg("60")
        .env("CHROMIUM", &browser)
        .output()
        .expect("node runs");
    // Whether the run had already ended when the page was drawn.
    let ended_first = run.0.try_wait().ok().flatten().is_some();
    let status = wait_exit(&mut run, Duration::from_secs(120));
    assert!(
        seen.status.success(),
        "the browser test failed:\n{}",
        String::from_utf8_lossy(&seen.stderr)
    );
    assert!(status.success(), "the run failed: {status}");
    let seen: Value = serde_json::from_slice(&seen.stdout).expect("the page's state as JSON");
    println!("the page drew: {}; {}", seen["points"], seen["status"]);
    // Connected when drawn, or, when the run had ended first (a stalling host made
    // it slow), saying it is disconnected: the plots below show it had data.
    let status = seen["status"].as_str().unwrap_or("");
    assert!(
        seen["connected"] == true || (ended_first && status.starts_with("disconnected")),
        "{status} (the run had ended first: {ended_first})"
    );
    assert_eq!(
        seen["errors"].as_array().map(Vec::len),
        Some(0),
        "{}",
        seen["errors"]
    );
    assert_eq!(seen["canvases"], 8, "one canvas per plot");
    for plot in ["soc", "soc-estimate", "power-estimate"] {
        assert!(
            seen["points"][plot].as_u64() > Some(100),
            "{plot}: {}",
            seen["points"]
        );
    }
    // Every edge's funnel ratio, from the observer, 20 times a second.
    for plot in ["funnel-power", "funnel-soc"] {
        assert!(
            seen["points"][plot].as_u64() > Some(50),
            "{plot}: {}",
            seen["points"]
        );
    }
    // Once a second, from the observer's counts over every tick.
    for plot in ["lateness", "recorder"] {
        assert!(
            seen["points"][plot].as_u64() >= Some(5),
            "{plot}: {}",
            seen["points"]
        );
    }
    let events: Vec<&str> = seen["events"]
        .as_array()
        .expect("events")
        .iter()
        .filter_map(Value::as_str)
        .collect();
    for text in [
        "scenario: kill battery 2",
        "scenario: restart battery 2",
        "FunnelStarted (peer 2)",
    ] {
        assert!(
            events.iter().any(|e| e.contains(text)),
            "{text}: {events:?}"
        );
    }
    let png = std::fs::metadata(&screenshot).expect("screenshot written");
    assert!(png.len() > 50_000, "screenshot of {} bytes", png.len());
    // The log is not an artifact worth keeping; the report and the picture are.
    let _ = std::fs::remove_file(out.join("run.mcap"));
    println!("screenshot: {}", screenshot.display());
    assert!(common::shm_files_of(&run_id).is_empty());
}

/// `--live` on an address that is taken: the run does not start, the error says
/// which address and why, and nothing of the run is left behind. The flag's
/// help says what binding beyond this host exposes.
#[test]
fn a_taken_live_address_stops_the_run_before_it_starts() {
    let _one = common::machine::alone();
    let taken = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
    let addr = taken.local_addr().expect("addr").to_string();
    let out = Scratch::new("live-taken");
    let run_id = format!("livetaken{}", std::process::id());
    let o = Command::new(env!("CARGO_BIN_EXE_bess-hil"))
        .args([
            "run", "default", "--ticks", "200", "--live", &addr, "--run-id", &run_id,
        ])
        .arg("--out")
        .arg(&*out)
        .output()
        .expect("bess-hil runs");
    let err = common::text(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains(&addr) && err.contains("in use"), "{err}");
    assert!(common::processes_of(&run_id).is_empty());
    assert!(common::shm_files_of(&run_id).is_empty());
    let help = common::bess_hil(&["run", "--help"]);
    let help = common::text(&help.stdout);
    assert!(
        help.contains("--live") && help.contains("127.0.0.1"),
        "{help}"
    );
    assert!(help.contains("unauthenticated"), "{help}");
}
