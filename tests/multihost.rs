//! Runs across hosts, on hosts simulated on this machine (root only): network
//! namespaces joined by veth pairs, each with private `/dev/shm` and
//! `/tmp/iceoryx2` ([`common::hosts`]). This tier holds the harness's own test
//! so far: the bridge that carries a run across hosts is issue 12's next step.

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
