//! `bess-hil live`: attach the live observer to a run that is already going.

use super::*;
use std::net::SocketAddr;

#[derive(clap::Args)]
pub struct Args {
    /// The run's id (its iceoryx2 namespace), as `bess-hil run` printed it or was
    /// given with --run-id.
    #[arg(long)]
    pub run_id: String,
    /// The scenario the run plays: a built-in name, or the file the run read (with
    /// --ticks or --tick-rate-hz that is OUT/scenario.toml: the services' QoS
    /// depend on the tick rate). Default: the one the run's card names (every
    /// `bess-hil run` on this host leaves one with its namespace files while it
    /// goes).
    #[arg(long)]
    pub scenario: Option<String>,
    /// Foxglove WebSocket address; the dashboard is served at port + 1. Anything
    /// but 127.0.0.1 exposes every sample of the run, unauthenticated.
    #[arg(long, default_value = bess_live::DEFAULT_ADDR)]
    pub addr: SocketAddr,
    /// Samples per second per series forwarded (0: every sample); the same flag
    /// as `bess-hil run --live-rate-hz` (`--rate-hz` is an older spelling of it).
    #[arg(long = "live-rate-hz", alias = "rate-hz", value_name = "HZ", default_value_t = bess_live::DEFAULT_RATE_HZ)]
    pub rate_hz: f64,
    /// Write the observer's final counters (per channel: received, forwarded,
    /// downsampled, lost; the plant's misses) here as JSON.
    #[arg(long, value_name = "FILE")]
    pub stats_out: Option<PathBuf>,
}

pub fn run(a: Args) -> Result<()> {
    let scenario = match &a.scenario {
        Some(s) => s.clone(),
        None => {
            let card = bess_bus::scenario_card(&a.run_id);
            let Some(path) = bess_bus::read_scenario_card(&a.run_id) else {
                return Err(bess_run::fail(
                    bess_run::exit::ERROR,
                    format!(
                        "no run {:?} is going on this host: it has no scenario card ({}); \
                         check the id bess-hil run printed, or name the scenario with --scenario",
                        bess_bus::sanitize_run_id(&a.run_id),
                        card.display()
                    ),
                ));
            };
            path.to_string_lossy().into_owned()
        }
    };
    let (_, source) = bess_hil::scenarios::load(&scenario)?;
    // Ctrl-C reaches bess-live too (same process group); this process stays to
    // remove its scratch copy of a built-in scenario.
    bess_run::process::sys::catch_stop_signals();
    let scratch = std::env::temp_dir().join(format!("bess-live-{}", std::process::id()));
    let status = bess_hil::scenarios::as_file(&source, &scratch).and_then(|path| {
        let run = bess_run::RunArgs {
            scenario: path,
            run_id: a.run_id.clone(),
            // bess-live serves a run of either mode alike: it takes a mode, unread.
            mode: bess_run::Mode::Realtime,
        };
        let mut c = bess_hil::launch::live::command(&run, a.addr, a.rate_hz)?;
        if let Some(out) = &a.stats_out {
            c.arg("--stats-out").arg(out);
        }
        c.status().context("starting bess-live")
    });
    let _ = std::fs::remove_dir_all(&scratch);
    let status = status?;
    if !status.success() {
        return Err(bess_run::fail(
            status.code().map_or(bess_run::exit::ERROR, |c| c as u8),
            format!("bess-live failed ({status})"),
        ));
    }
    Ok(())
}
