//! `bess-hil run --live`: the live observer (`bess-live`) started with the run and
//! stopped after it; and `bess-hil live`, which attaches one to a run that is
//! already going. The observer is read-only: the run neither waits for it nor
//! fails with it (if it dies mid-run, the launcher says so and the run goes on;
//! one that cannot start, e.g. on a taken address, stops the run before it
//! starts: the user asked to watch it).

use super::processes::{describe, sibling, spawn_announced, Proc};
use anyhow::Result;
use bess_run::{run_dir, RunArgs};
use std::net::SocketAddr;
use std::path::Path;
use std::process::Command;
use std::time::Duration;

/// The live-view flags of `bess-hil run`.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct LiveArgs {
    /// Watch the run live: every channel over the Foxglove WebSocket protocol at
    /// ADDR (default 127.0.0.1:8765; open it in Foxglove or Lichtblick) and the
    /// built-in dashboard at http://HOST:PORT+1/. Anything but 127.0.0.1 exposes
    /// every sample of the run, unauthenticated, to whoever reaches ADDR.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = bess_live::DEFAULT_ADDR, value_parser = parse_addr)]
    pub live: Option<SocketAddr>,
    /// Samples per second per series the live view forwards (0: every sample).
    #[arg(long, value_name = "HZ", default_value_t = bess_live::DEFAULT_RATE_HZ)]
    pub live_rate_hz: f64,
}

/// `HOST:PORT`; a scenario given where the address goes (`run --live default`)
/// is recognised and the right order suggested.
pub fn parse_addr(s: &str) -> Result<SocketAddr, String> {
    s.parse().map_err(|e| {
        if crate::scenarios::builtin(s).is_some() || s.ends_with(".toml") {
            format!("{s:?} is a scenario, not an address: did you mean `bess-hil run {s} --live`?")
        } else {
            format!(
                "{s:?}: {e} (expected HOST:PORT, e.g. {})",
                bess_live::DEFAULT_ADDR
            )
        }
    })
}

/// The observer's command line for run `run`: the one place it is built.
pub fn command(run: &RunArgs, addr: SocketAddr, rate_hz: f64) -> Result<Command> {
    let mut c = Command::new(sibling("bess-live")?);
    c.args(run.to_args())
        .args(["--addr", &addr.to_string()])
        .args(["--rate-hz", &rate_hz.to_string()]);
    Ok(c)
}

/// The observer a run started, and the thread passing its output on.
pub(super) struct Observer {
    proc: Proc,
    echo: Option<std::thread::JoinHandle<()>>,
    told: bool,
}

impl Observer {
    /// Says once if the observer failed while the run goes on (a clean exit means
    /// it saw the run's last measurement: the run is ending, nothing to say).
    pub(super) fn watch(&mut self) {
        if let Ok(Some(status)) = self.proc.poll() {
            if !self.told && !status.success() {
                self.told = true;
                eprintln!(
                    "bess-hil: bess-live ended ({}) during the run; the run goes on without a live view",
                    describe(status)
                );
            }
        }
    }

    /// SIGTERM, up to 5 s to let its clients see the end, then SIGKILL; its last
    /// lines (its counters) are printed before the report.
    pub(super) fn stop(&mut self) {
        self.proc.terminate(Duration::from_secs(5));
        if let Some(echo) = self.echo.take() {
            let _ = echo.join();
        }
    }
}

/// Starts the observer of run `run`, which is starting (its counters go to
/// `out/live.json`); `None` without `--live`.
pub(super) fn start(args: &LiveArgs, run: &RunArgs, out: &Path) -> Result<Option<Observer>> {
    let Some(addr) = args.live else {
        return Ok(None);
    };
    let mut c = command(run, addr, args.live_rate_hz)?;
    c.arg("--stats-out").arg(out.join(run_dir::LIVE));
    // It exits by itself when it sees the run's stop; the launcher stops it anyway.
    c.args(["--idle-exit-s", "3600"]);
    let (child, _, echo) = spawn_announced(c, "bess-live", "bess-live: run", true)?;
    Ok(Some(Observer {
        proc: Proc::new("bess-live".into(), child),
        echo: Some(echo),
        told: false,
    }))
}
