//! Simulated hosts on one machine (root only; `../shared/notes/multi-host.md`).
//!
//! Each host is a network namespace with its own IPC and mount namespace and
//! private tmpfs on `/dev/shm` and `/tmp/iceoryx2`, so no two hosts share an
//! iceoryx2 service. Host 0 is joined to every other host `i` by a veth pair on
//! 10.213.`i`.0/30 (host 0 at .1, host `i` at .2; host `i` reaches host 0's
//! other addresses through it) and nothing else: no route leads out of them. A holder process (`sleep`) owns each host's namespaces, and
//! every process of a host enters them with `nsenter`.
//!
//! Everything is made under names with this test process's id and removed on
//! drop — the holders by PID, the namespaces (and with them their veth ends) by
//! the names made here — also when the test fails halfway through making them.

use std::io::BufRead;
use std::net::Ipv4Addr;
use std::path::Path;
use std::process::{Child, Command, Stdio};

/// One host: its network namespace and the process holding its namespaces.
pub struct Host {
    pub netns: String,
    holder: Child,
}

/// Hosts made for one test; removed on drop.
pub struct Hosts {
    /// Network namespaces made so far (removed even before a holder runs in them).
    netns: Vec<String>,
    /// veth pairs made so far (their root-namespace ends, should a move fail).
    veths: Vec<String>,
    pub hosts: Vec<Host>,
    /// Which of this process's [`Hosts`] it is (in its interface names).
    serial: usize,
}

fn ip(args: &[&str]) {
    let out = Command::new("ip")
        .args(args)
        .output()
        .expect("ip (iproute2) runs");
    assert!(
        out.status.success(),
        "ip {}: {}",
        args.join(" "),
        String::from_utf8_lossy(&out.stderr)
    );
}

impl Hosts {
    /// `n` hosts; their namespace names start with `tag` and this process's id.
    pub fn new(tag: &str, n: usize) -> Hosts {
        assert!((1..=200).contains(&n), "1..=200 hosts");
        let pid = std::process::id();
        static MADE: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
        let mut h = Hosts {
            netns: Vec::new(),
            veths: Vec::new(),
            hosts: Vec::new(),
            serial: MADE.fetch_add(1, std::sync::atomic::Ordering::Relaxed) % 100,
        };
        for i in 0..n {
            let name = format!("{tag}{pid}h{i}");
            ip(&["netns", "add", &name]);
            h.netns.push(name.clone());
            ip(&["-n", &name, "link", "set", "lo", "up"]);
        }
        for i in 1..n {
            // Interface names have at most 15 bytes.
            let (a, b) = h.veth(i);
            ip(&["link", "add", &a, "type", "veth", "peer", "name", &b]);
            h.veths.push(a.clone());
            let (hub, host) = (h.netns[0].clone(), h.netns[i].clone());
            ip(&["link", "set", &a, "netns", &hub]);
            ip(&["link", "set", &b, "netns", &host]);
            let (hub_addr, host_addr) = Hosts::link(i);
            ip(&[
                "-n",
                &hub,
                "addr",
                "add",
                &format!("{hub_addr}/30"),
                "dev",
                &a,
            ]);
            ip(&[
                "-n",
                &host,
                "addr",
                "add",
                &format!("{host_addr}/30"),
                "dev",
                &b,
            ]);
            ip(&["-n", &hub, "link", "set", &a, "up"]);
            ip(&["-n", &host, "link", "set", &b, "up"]);
            // Host i reaches every address of host 0 (not only its link's).
            let via = hub_addr.to_string();
            ip(&["-n", &host, "route", "add", "10.213.0.0/16", "via", &via]);
        }
        for i in 0..n {
            let netns = h.netns[i].clone();
            let mut holder = Command::new("ip")
                .args(["netns", "exec", &netns])
                .args(["unshare", "--ipc", "--mount", "--propagation", "private"])
                .args([
                    "sh",
                    "-c",
                    "mount -t tmpfs tmpfs /dev/shm && mkdir -p /tmp/iceoryx2 \
                     && mount -t tmpfs tmpfs /tmp/iceoryx2 && echo ready && exec sleep infinity",
                ])
                .stdout(Stdio::piped())
                .spawn()
                .expect("ip netns exec unshare");
            let ready = holder.stdout.take().map(|out| {
                let mut line = String::new();
                let _ = std::io::BufReader::new(out).read_line(&mut line);
                line
            });
            // ip netns exec and unshare exec (no fork): the child is the holder.
            h.hosts.push(Host { netns, holder });
            assert_eq!(
                ready.as_deref().map(str::trim),
                Some("ready"),
                "host {i}'s private /dev/shm and /tmp/iceoryx2"
            );
        }
        h
    }

    /// Link `i`'s addresses: (host 0's end, host `i`'s end).
    pub fn link(i: usize) -> (Ipv4Addr, Ipv4Addr) {
        let i = u8::try_from(i).expect("at most 255 links");
        (Ipv4Addr::new(10, 213, i, 1), Ipv4Addr::new(10, 213, i, 2))
    }

    /// Link `i`'s veth interface names: (host 0's end, host `i`'s end); unique
    /// per [`Hosts`] of this process (at most 15 bytes).
    pub fn veth(&self, i: usize) -> (String, String) {
        let (pid, k) = (std::process::id(), self.serial);
        (format!("b{pid}{k}a{i}"), format!("b{pid}{k}b{i}"))
    }

    /// `program` to run on host `i` (in its namespaces; the working directory
    /// is `/`, so give absolute paths).
    pub fn command(&self, i: usize, program: impl AsRef<Path>) -> Command {
        let mut c = Command::new("nsenter");
        c.args(["-t", &self.hosts[i].holder.id().to_string()])
            .args(["--net", "--ipc", "--mount", "--"])
            .arg(program.as_ref());
        c
    }

    /// The run's files on each host's private `/dev/shm` and `/tmp/iceoryx2`
    /// (the machine's own are `shm_files_of`'s): `host i: path` each. Called
    /// before the hosts are dropped, since their tmpfs goes with them.
    pub fn files_of(&self, run_id: &str) -> Vec<String> {
        let pattern = format!("bess_{run_id}_*");
        let mut left = Vec::new();
        for i in 0..self.hosts.len() {
            let out = self
                .command(i, "find")
                .args(["/dev/shm", "/tmp/iceoryx2", "-name", &pattern])
                .output()
                .expect("find on a host");
            assert!(out.status.success(), "find on host {i}: {:?}", out);
            left.extend(
                String::from_utf8_lossy(&out.stdout)
                    .lines()
                    .map(|l| format!("host {i}: {l}")),
            );
        }
        left
    }

    /// Nothing of the run is left on any host; then the hosts go (the machine's
    /// own files are `shm_files_of`'s to check).
    pub fn assert_nothing_left(self, run_id: &str) {
        let left = self.files_of(run_id);
        drop(self);
        assert!(left.is_empty(), "left on the hosts: {left:?}");
    }

    /// The PID of host `i`'s holder.
    pub fn holder(&self, i: usize) -> u32 {
        self.hosts[i].holder.id()
    }

    /// The network namespaces a test's hosts have (to check nothing is left).
    pub fn existing(tag: &str) -> Vec<String> {
        let out = Command::new("ip").args(["netns", "list"]).output();
        let prefix = format!("{tag}{}h", std::process::id());
        String::from_utf8_lossy(&out.map(|o| o.stdout).unwrap_or_default())
            .lines()
            .filter_map(|l| l.split_whitespace().next())
            .filter(|n| n.starts_with(&prefix))
            .map(str::to_string)
            .collect()
    }
}

impl Drop for Hosts {
    fn drop(&mut self) {
        for h in &mut self.hosts {
            let _ = h.holder.kill();
            let _ = h.holder.wait();
        }
        for name in &self.netns {
            let _ = Command::new("ip").args(["netns", "del", name]).status();
        }
        // A veth end still in the root namespace (a move that failed) goes too;
        // one that moved went with its namespace and is not found.
        for veth in &self.veths {
            let _ = Command::new("ip")
                .args(["link", "del", veth])
                .stderr(Stdio::null())
                .status();
        }
    }
}

/// A netem stand-in on one link (`link_emulator.py`): every packet leaving
/// either end of the veth is held for a fixed delay and a share of them dropped,
/// by an NFQUEUE rule in each end's namespace and the emulator beside it. The
/// rules go with the namespaces; the emulators are killed on drop.
pub struct LinkEmulator {
    ends: Vec<(super::procs::Reaped, std::sync::mpsc::Receiver<String>)>,
}

/// What one end's emulator did (its closing line).
#[derive(Debug, Clone, Copy)]
pub struct Emulated {
    pub packets: u64,
    pub dropped: u64,
    pub hold_p50_us: f64,
}

impl Hosts {
    /// Delays every packet on link `i` by `delay_ms` and drops `loss_percent` %
    /// of them, each way; returns once both ends' emulators are bound.
    pub fn emulate_link(&self, i: usize, delay_ms: f64, loss_percent: f64) -> LinkEmulator {
        let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/common/link_emulator.py");
        let mut ends = Vec::new();
        for (host, dev) in [(0, self.veth(i).0), (i, self.veth(i).1)] {
            let rule = self
                .command(host, "/usr/sbin/iptables")
                .args([
                    "-A",
                    "OUTPUT",
                    "-o",
                    &dev,
                    "-j",
                    "NFQUEUE",
                    "--queue-num",
                    "0",
                ])
                .output()
                .expect("iptables runs");
            assert!(
                rule.status.success(),
                "iptables NFQUEUE on {dev}: {}",
                String::from_utf8_lossy(&rule.stderr)
            );
            let (child, lines) = super::procs::spawn_lines(
                self.command(host, "python3")
                    .arg(script)
                    .args(["--delay-ms", &delay_ms.to_string()])
                    .args(["--loss-percent", &loss_percent.to_string()])
                    .args(["--seed", &(host + 1).to_string()]),
            );
            let ready = lines.recv_timeout(std::time::Duration::from_secs(20));
            assert_eq!(ready.as_deref(), Ok("ready"), "link emulator on {dev}");
            ends.push((child, lines));
        }
        LinkEmulator { ends }
    }
}

impl LinkEmulator {
    /// Stops both ends (SIGTERM) and gives what each did: (host 0's end, the
    /// other's).
    pub fn finish(mut self) -> Vec<Emulated> {
        let mut out = Vec::new();
        for (child, lines) in &mut self.ends {
            bess_run::process::sys::signal(child.0.id(), bess_run::process::sys::SIGTERM);
            let line = lines
                .recv_timeout(std::time::Duration::from_secs(10))
                .expect("the link emulator's closing line");
            let field = |name: &str| -> f64 {
                line.split_whitespace()
                    .skip_while(|w| *w != name)
                    .nth(1)
                    .and_then(|v| v.parse().ok())
                    .unwrap_or_else(|| panic!("{name} in {line:?}"))
            };
            out.push(Emulated {
                packets: field("packets") as u64,
                dropped: field("dropped") as u64,
                hold_p50_us: field("p50"),
            });
        }
        out
    }
}
