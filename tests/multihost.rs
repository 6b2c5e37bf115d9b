//! Runs across hosts, on hosts simulated on this machine (root only): network
//! namespaces joined by veth pairs, each with private `/dev/shm` and
//! `/tmp/iceoryx2` ([`common::hosts`]), a `bess-bridge` on each carrying the
//! run's samples over zenoh on their veth.

mod common;

use common::hosts::Hosts;
use common::procs::{address_after, spawn_lines, wait_exit};
use common::Scratch;
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::path::Path;
use std::time::Duration;

fn is_root() -> bool {
    bess_bus::process::sys::is_root()
}

/// A realtime run on host B: host A sees none of its iceoryx2 services (attaching
/// by its id is refused there, as it is not on B), nor does the machine itself;
/// A reaches B's live dashboard over their veth, the machine cannot; everything
/// the harness made is gone afterwards.
#[test]
fn namespaced_hosts_share_no_services_and_reach_each_other_only_over_their_link() {
    if !is_root() {
        eprintln!("skipped: network namespaces need root (CI runs as root)");
        return;
    }
    common::ensure_built();
    let bin = env!("CARGO_BIN_EXE_bess-hil");
    let out = Scratch::new("multihost-isolation");
    let run_id = format!("mhiso{}", std::process::id());
    let (holders, made) = {
        let hosts = Hosts::new("bmh", 2);
        let (_, b_addr) = Hosts::link(1);
        let (mut run, lines) = spawn_lines(
            hosts
                .command(1, bin)
                .args(["run", "default", "--ticks", "8000", "--run-id", &run_id])
                .args(["--live", &format!("{b_addr}:0")])
                .arg("--out")
                .arg(&*out),
        );
        let ws = address_after(&lines, "ws://");
        let dashboard: SocketAddr = address_after(&lines, "http://")
            .parse()
            .expect("dashboard address");
        assert_eq!(dashboard.ip(), b_addr, "bound where it was asked to");

        // On host A there is no such run: no card, no live process.
        for args in [
            vec!["live", "--run-id", &run_id],
            vec!["live", "--run-id", &run_id, "--scenario", "default"],
        ] {
            let a = hosts.command(0, bin).args(&args).output().expect("runs");
            let err = String::from_utf8_lossy(&a.stderr);
            assert_eq!(a.status.code(), Some(2), "host A, {args:?}: {err}");
            assert!(err.contains("no run"), "{err}");
        }
        // On B the same attaches: A's refusal is the isolation, not the id.
        let (mut second, second_lines) = spawn_lines(hosts.command(1, bin).args([
            "live",
            "--run-id",
            &run_id,
            "--addr",
            "127.0.0.1:0",
        ]));
        address_after(&second_lines, "ws://");
        // Nor does the machine itself see the run's files.
        assert!(common::shm_files_of(&run_id).is_empty());
        assert!(!bess_bus::scenario_card(&run_id).exists());

        // A reaches B's dashboard over the veth; the machine has no route there.
        let script = format!(
            "exec 3<>/dev/tcp/{}/{} && printf 'GET /config.json HTTP/1.0\\r\\n\\r\\n' >&3 && cat <&3",
            dashboard.ip(),
            dashboard.port()
        );
        let got = hosts
            .command(0, "/bin/bash")
            .args(["-c", &script])
            .output()
            .expect("bash on host A");
        let body = String::from_utf8_lossy(&got.stdout);
        let port = ws.rsplit(':').next().expect("port");
        assert!(
            body.contains("200 OK") && body.contains(&format!("\"ws_port\":{port}")),
            "host A got: {body}"
        );
        let from_machine = TcpStream::connect_timeout(&dashboard, Duration::from_millis(500));
        if let Ok(mut s) = from_machine {
            // Connected: then nothing may answer (it would be another host's).
            let _ = s.write_all(b"GET /config.json HTTP/1.0\r\n\r\n");
            let mut text = String::new();
            let _ = s.read_to_string(&mut text);
            assert!(!text.contains("ws_port"), "the machine reached host B");
        }

        let status = wait_exit(&mut run, Duration::from_secs(90));
        assert!(status.success(), "the run on host B: {status}");
        assert!(wait_exit(&mut second, Duration::from_secs(30)).success());
        let report = std::fs::read_to_string(out.join("report.json")).expect("report");
        let report: serde_json::Value = serde_json::from_str(&report).expect("JSON");
        assert_eq!(report["ticks"], 8000);
        let holders = [hosts.holder(0), hosts.holder(1)];
        let made = Hosts::existing("bmh");
        (holders, made)
    };
    // Dropped: every namespace and holder made is gone.
    assert_eq!(made.len(), 2, "{made:?}");
    assert!(
        Hosts::existing("bmh").is_empty(),
        "{:?}",
        Hosts::existing("bmh")
    );
    for pid in holders {
        assert!(
            !Path::new(&format!("/proc/{pid}")).exists()
                || std::fs::read_to_string(format!("/proc/{pid}/stat"))
                    .is_ok_and(|s| s.contains(") Z ")),
            "holder {pid} still runs"
        );
    }
}

/// The hosts file the tests use: `default` split over the harness's first link
/// (plant, 1 and 2 on host a = 10.213.1.1; 3 and 4 on host b = 10.213.1.2).
fn two_hosts_file() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("config/hosts/default-two-hosts.toml")
}

/// Lockstep `default` with batteries 3 and 4 on another host: every setpoint and
/// the report bit-identical to `sim`, the log complete with nothing lost, and
/// nothing left on either host or the machine.
#[test]
fn lockstep_across_two_hosts_is_bit_identical_to_sim() {
    if !is_root() {
        eprintln!("skipped: network namespaces need root (CI runs as root)");
        return;
    }
    common::ensure_bridge_built();
    let bin = env!("CARGO_BIN_EXE_bess-hil");
    let file = two_hosts_file();
    let out = Scratch::new("multihost-lockstep");
    let run_id = format!("mhlock{}", std::process::id());
    let hosts = Hosts::new("bml", 2);
    // Host b first: its bridge and agents wait for the plant.
    let (mut b, b_lines) = spawn_lines(
        hosts
            .command(1, bin)
            .args(["host", "b", "--hosts"])
            .arg(&file)
            .args(["--scenario", "default", "--run-id", &run_id])
            .args(["--mode", "lockstep"]),
    );
    address_after(&b_lines, "ready on tcp/");
    let t0 = std::time::Instant::now();
    let a = hosts
        .command(0, bin)
        .args(["run", "default", "--mode", "lockstep", "--hosts"])
        .arg(&file)
        .args(["--run-id", &run_id, "--out"])
        .arg(&*out)
        .output()
        .expect("bess-hil run on host a");
    let wall = t0.elapsed();
    let said = format!(
        "{}{}",
        String::from_utf8_lossy(&a.stdout),
        String::from_utf8_lossy(&a.stderr)
    );
    assert!(a.status.success(), "the run on host a:\n{said}");
    let b_status = wait_exit(&mut b, Duration::from_secs(30));
    assert!(b_status.success(), "host b: {b_status}");

    let v = common::load("default");
    let mut sim = bess_hil::Sim::new(&v);
    sim.setpoint_log = Some(Vec::new());
    while !sim.done() {
        sim.step();
    }
    let expected = common::setpoint_log_of(&mut sim);
    let (log, files) = bess_hil::replay::load(&[out.join("run.mcap")]).expect("a readable log");
    let got = common::logged_setpoints(&log);
    assert_eq!(got.len(), 4 * 20_000);
    common::assert_setpoints_identical(&got, &expected);
    let mut sim_r = serde_json::to_value(sim.report()).expect("json");
    sim_r["scenario"] = serde_json::json!("default");
    let strip = |mut r: serde_json::Value| {
        if let Some(o) = r.as_object_mut() {
            for k in ["timing", "agents", "recording", "schedulability"] {
                o.remove(k);
            }
        }
        r
    };
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).expect("report"))
            .expect("JSON");
    assert_eq!(strip(report.clone()), sim_r, "the run's report vs sim's");
    let replayed = bess_hil::replay::report(&log, &files).expect("replay");
    assert_eq!(
        strip(serde_json::to_value(&replayed).expect("json")),
        sim_r,
        "replayed from the log"
    );
    assert!(log.complete);
    assert_eq!(report["recording"]["lost"], 0, "{}", report["recording"]);
    // Every edge message of the remote agents is in the log: the same count as sim's.
    let edges_logged = log
        .messages
        .iter()
        .filter(|m| m.topic.starts_with("bess/edge/"))
        .count();
    let sim_messages: u64 = sim_r["estimators"]
        .as_array()
        .expect("estimators")
        .iter()
        .flat_map(|e| e["events"].as_array().cloned().unwrap_or_default())
        .map(|d| d["messages_on_wire"].as_u64().unwrap_or(0))
        .sum();
    assert_eq!(
        edges_logged as u64, sim_messages,
        "edge messages logged vs sim's"
    );
    println!(
        "lockstep across 2 hosts: {} ticks in {:.2} s ({:.0} ticks/s), setpoints and report bit-identical to sim, {edges_logged} edge messages, 0 lost",
        20_000,
        wall.as_secs_f64(),
        20_000.0 / wall.as_secs_f64()
    );
    drop(hosts);
    assert!(Hosts::existing("bml").is_empty());
    assert!(common::shm_files_of(&run_id).is_empty());
}
