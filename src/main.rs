//! `bess-hil`: the command-line front end. Thin: parses arguments, loads and
//! validates scenarios, calls the library, prints.

use anyhow::{Context, Result};
use bess_config::ValidScenario;
use clap::{Parser, Subcommand};
use std::path::{Path, PathBuf};

#[derive(Parser)]
#[command(
    name = "bess-hil",
    version,
    about = "Hardware-in-the-loop runtime for distributed BESS power allocation with prescribed performance",
    long_about = "Hardware-in-the-loop runtime for distributed BESS power allocation.\n\n\
Each battery agent runs two distributed average-tracking estimators with prescribed \
performance (PPC funnel, eq. 9a-9d), allocates its power by eq. (Pcal) and talks to \
its neighbours only when an event or self trigger fires.\n\n\
SCENARIO is a TOML file (see config/README.md) or the name of a built-in scenario \
from config/scenarios/ (default, case1-event, case2-baseline, case3-plug-and-play, \
case4-12-bess, case5-self-trigger, fault-*, scale-16/32/64).\n\n\
A recorded run's log (OUT/run.mcap) is enough for everything offline: `replay \
report|verify|plot|export|play`, `timing`, `recover`."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Validate a scenario and print a summary (n, edges, diameter, λmax, step limit).
    Check {
        /// Scenario file or built-in name.
        scenario: String,
    },
    /// The main job: play a scenario as separate processes (one bess-plant, one
    /// bess-agent per battery) over iceoryx2 shared memory, then print the report.
    /// Exits non-zero if a process failed or a claim of the paper was violated.
    Run {
        /// Scenario file or built-in name.
        scenario: String,
        /// realtime: the plant ticks at the scenario's tick_rate_hz on absolute
        /// deadlines; lockstep: it waits for every setpoint of a tick, as fast as
        /// possible, bit-identical to `sim`.
        #[arg(long, value_enum, default_value = "realtime")]
        mode: bess_hil::runtime::Mode,
        /// After a missed deadline (realtime): skip to the next grid point or catch up.
        #[arg(long, value_enum, default_value = "skip")]
        policy: bess_hil::runtime::plant::OverrunPolicy,
        /// Directory for the run's files (report.json, setpoints.csv).
        #[arg(long, default_value = "out")]
        out: PathBuf,
        /// Also write the report as JSON to this file.
        #[arg(long, value_name = "SUMMARY")]
        json: Option<PathBuf>,
        /// Run id (iceoryx2 namespace); default: scenario name + pid.
        #[arg(long)]
        run_id: Option<String>,
        #[command(flatten)]
        controls: bess_hil::runtime::launcher::RunControls,
        /// Do not record the run to OUT/run.mcap.
        #[arg(long)]
        no_record: bool,
        #[command(flatten)]
        segments: bess_hil::runtime::recorder::SegmentArgs,
        #[command(flatten)]
        supervision: bess_hil::runtime::launcher::SupervisionArgs,
        /// Override the scenario's plant tick rate (realtime).
        #[arg(long, value_name = "HZ")]
        tick_rate_hz: Option<f64>,
        /// Override the scenario's length: play this many ticks.
        #[arg(long, value_name = "N")]
        ticks: Option<u64>,
        /// Fail (exit 6) if more than this fraction of ticks missed their deadline.
        #[arg(long, value_name = "FRACTION")]
        max_miss_rate: Option<f64>,
        /// Fail (exit 6) if the plant's p99 wake-up lateness exceeds this many µs.
        #[arg(long, value_name = "US")]
        max_p99_lateness_us: Option<f64>,
    },
    /// Rewrite a killed recorder's file (no summary, no index) as a complete MCAP
    /// file: every message up to the last complete chunk, indexed.
    Recover {
        /// The damaged .mcap file.
        input: PathBuf,
        /// Where to write the complete file.
        output: PathBuf,
    },
    /// Run the paper's five cases in lockstep, recorded, and draw every figure from
    /// their logs: OUT/<case>/run.mcap and OUT/<case>/figures/*.{png,svg}.
    Figures {
        /// Output directory.
        #[arg(long, default_value = "figures")]
        out: PathBuf,
    },
    /// Same-run baselines for timing figures: a bare clock_nanosleep loop, a raw
    /// iceoryx2 ping-pong. Figures as text, or JSON with --json.
    Baseline {
        #[command(subcommand)]
        what: BaselineCommand,
    },
    /// The schedulability report of a recorded run: plant lateness percentiles and
    /// histogram, compute and idle time, overruns, late setpoints, agent compute,
    /// chain and edge latency, recorder lag, CPU per process.
    Timing {
        #[command(flatten)]
        log: LogArgs,
        /// Also write it as JSON to this file.
        #[arg(long, value_name = "OUT")]
        json: Option<PathBuf>,
        /// Fail (exit 6) if more than this fraction of ticks missed their deadline.
        #[arg(long, value_name = "FRACTION")]
        max_miss_rate: Option<f64>,
        /// Fail (exit 6) if the plant's p99 wake-up lateness exceeds this many µs.
        #[arg(long, value_name = "US")]
        max_p99_lateness_us: Option<f64>,
    },
    /// Offline tools on a recorded run's MCAP log.
    Replay {
        #[command(subcommand)]
        what: ReplayCommand,
    },
    /// Play a scenario deterministically in one process and print its report.
    Sim {
        /// Scenario file or built-in name.
        scenario: String,
        /// Also write the report as JSON to this file.
        #[arg(long, value_name = "OUT")]
        json: Option<PathBuf>,
        /// Also write every message sent (tick, time, directed edge, estimator, kind) as CSV.
        #[arg(long, value_name = "CSV")]
        messages: Option<PathBuf>,
        /// Hide the progress bar.
        #[arg(long)]
        quiet: bool,
    },
}

#[derive(Subcommand)]
enum BaselineCommand {
    /// A bare absolute-deadline clock_nanosleep loop (skip policy after a miss).
    Sleep {
        #[arg(long, default_value_t = 1000.0)]
        rate_hz: f64,
        #[arg(long, default_value_t = 10.0)]
        seconds: f64,
        #[command(flatten)]
        controls: bess_hil::runtime::controls::ControlArgs,
        #[arg(long, value_name = "OUT")]
        json: Option<PathBuf>,
    },
    /// A raw iceoryx2 ping-pong with the plant→agents→plant pattern: one pinger,
    /// PEERS pong processes, blocking waits; round trip per reply.
    Pingpong {
        #[arg(long, default_value_t = 1)]
        peers: usize,
        #[arg(long, default_value_t = 20_000)]
        rounds: u64,
        /// Pin the pinger to this CPU.
        #[arg(long)]
        ping_cpu: Option<usize>,
        /// Pin every pong to this CPU.
        #[arg(long)]
        pong_cpu: Option<usize>,
        /// SCHED_FIFO priority of the pinger (pongs one below).
        #[arg(long)]
        fifo: Option<i32>,
        #[arg(long, value_name = "OUT")]
        json: Option<PathBuf>,
    },
    /// Synthetic nominal load for a recorder started on the same run id: per tick a
    /// measurement, setpoint and telemetry sample per battery of SCENARIO, one plant
    /// tick and a wake-up, each battery from its own publisher.
    Flood {
        /// Scenario (sizes the services; e.g. scale-64).
        scenario: String,
        #[arg(long)]
        run_id: String,
        #[arg(long, default_value_t = 1000.0)]
        rate_hz: f64,
        #[arg(long, default_value_t = 5.0)]
        seconds: f64,
    },
    /// One pong peer (started by `pingpong`).
    #[command(hide = true)]
    Pong {
        #[arg(long)]
        run_id: String,
        #[arg(long)]
        id: usize,
        #[arg(long)]
        peers: usize,
        #[arg(long)]
        rounds: u64,
        #[arg(long)]
        cpu: Option<usize>,
        #[arg(long)]
        fifo: Option<i32>,
    },
}

/// One recorded run: a `.mcap` file, several segment files, or a directory of them.
#[derive(clap::Args)]
struct LogArgs {
    /// The run's .mcap file, its segment files, or a directory holding them. A
    /// killed, unfinished file is read up to its last complete chunk.
    #[arg(required = true, value_name = "FILE.mcap")]
    files: Vec<PathBuf>,
    /// Drop chunks that fail their CRC check instead of refusing the log; the
    /// result is then marked partial (exit 7) and lists what was dropped.
    #[arg(long)]
    skip_corrupt: bool,
}

#[derive(Subcommand)]
enum ReplayCommand {
    /// Recompute the run's report from the log alone (the scenario is attached to
    /// it): the paper's claims, timing from the plant's ticks, per-channel message
    /// counts and losses.
    Report {
        #[command(flatten)]
        log: LogArgs,
        /// Also write the report as JSON to this file.
        #[arg(long, value_name = "OUT")]
        json: Option<PathBuf>,
    },
    /// Re-execute every agent step from its recorded inputs and compare every
    /// recorded output bit for bit. Exits 1 at the first divergence.
    Verify {
        #[command(flatten)]
        log: LogArgs,
    },
    /// Draw the paper's figures (PNG and SVG): estimates vs true averages, |δ_l|
    /// under the funnel ρ_l, events per directed edge, SoC, output power and ΣP vs ΣD.
    Plot {
        #[command(flatten)]
        log: LogArgs,
        /// Directory for the figures.
        #[arg(long, default_value = "figures")]
        out: PathBuf,
    },
    /// Write one CSV per channel (stamps, then every field; floats exact).
    Export {
        #[command(flatten)]
        log: LogArgs,
        /// Directory for the CSV files.
        #[arg(long, value_name = "DIR")]
        csv: PathBuf,
    },
    /// Republish the run onto iceoryx2 services (namespace `bess_<RUN_ID>_`) with the
    /// original relative timing, so live agents or iceoryx2 tools can consume it.
    Play {
        #[command(flatten)]
        log: LogArgs,
        /// Playback speed factor (2 = twice as fast as recorded).
        #[arg(long, default_value_t = 1.0, conflicts_with = "max")]
        speed: f64,
        /// As fast as possible.
        #[arg(long)]
        max: bool,
        /// The namespace to publish into.
        #[arg(long, default_value = "play")]
        run_id: String,
        /// Leave out what these agents sent, so live agents can take their place.
        #[arg(long, value_delimiter = ',', value_name = "IDS")]
        exclude: Vec<u32>,
        /// Seconds to wait for subscribers before the first sample.
        #[arg(long, default_value_t = 1.0)]
        lead_in_s: f64,
    },
}

/// Where the built-in scenarios live (the repository's config/scenarios).
fn builtin_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("config")
        .join("scenarios")
}

/// Resolves a file path or a built-in scenario name and loads it.
fn load(scenario: &str) -> Result<ValidScenario> {
    Ok(bess_config::load(&resolve(scenario)?)?)
}

/// A scenario file path, or the built-in scenario of that name.
fn resolve(scenario: &str) -> Result<PathBuf> {
    let direct = PathBuf::from(scenario);
    let path = if direct.exists() {
        direct
    } else {
        let named = builtin_dir().join(format!("{scenario}.toml"));
        if named.exists() {
            named
        } else {
            anyhow::bail!(
                "no scenario file {scenario:?} and no built-in scenario of that name (built-ins are in {})",
                builtin_dir().display()
            );
        }
    };
    Ok(path)
}

fn main() -> std::process::ExitCode {
    // Output piped into `head` ends quietly, as in any Unix tool.
    // SAFETY: restoring the default disposition of SIGPIPE before any thread starts.
    unsafe { libc::signal(libc::SIGPIPE, libc::SIG_DFL) };
    match run(Cli::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::from(bess_hil::runtime::code_of(&e))
        }
    }
}

/// The paper's claims a run must meet (the report says which one failed).
fn claims_violated(r: &bess_hil::Report) -> Vec<String> {
    let mut bad = Vec::new();
    if r.non_finite_values > 0 {
        bad.push(format!("{} non-finite values", r.non_finite_values));
    }
    for e in &r.estimators {
        if e.funnel_reached_one {
            bad.push(format!(
                "{} funnel left (max |δ|/ρ = {:.3})",
                e.estimator, e.funnel_ratio_max
            ));
        }
    }
    bad
}

/// The scenario with a changed tick rate or length, validated again and written to
/// OUT/scenario.toml for the processes to read.
fn with_overrides(
    v: ValidScenario,
    path: &Path,
    tick_rate_hz: Option<f64>,
    ticks: Option<u64>,
    out: &Path,
) -> Result<(ValidScenario, PathBuf)> {
    let mut s = v.scenario;
    let uses_csv = s.batteries.iter().any(|b| {
        b.load
            .iter()
            .any(|t| matches!(t, bess_config::LoadTerm::Csv { .. }))
    });
    if uses_csv {
        anyhow::bail!(
            "{}: --tick-rate-hz/--ticks cannot rewrite a scenario with csv loads; edit a copy instead",
            path.display()
        );
    }
    if let Some(hz) = tick_rate_hz {
        s.time.tick_rate_hz = hz;
    }
    if let Some(n) = ticks {
        s.time.horizon = n as f64 * s.time.step;
    }
    let changed = format!("{} (with --tick-rate-hz/--ticks)", path.display());
    let v = bess_config::validate(s, &changed)?;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let file = out.join("scenario.toml");
    let text = toml::to_string(&v.scenario).context("writing the changed scenario as TOML")?;
    bess_hil::files::write_atomic(&file, text)?;
    Ok((v, file))
}

/// Opens a run's log and says so when it was cut short or damaged.
fn open_log(log: &LogArgs) -> Result<(bess_recorder::Log, Vec<PathBuf>)> {
    let options = bess_recorder::ReadOptions {
        skip_corrupt: log.skip_corrupt,
    };
    let (l, files) = bess_hil::replay::load_with(&log.files, options)?;
    if let Some(at) = l.truncated_at {
        eprintln!(
            "note: the log ends early (at byte {at} of {}): read up to its last complete record",
            l.bytes
        );
    } else if !l.complete {
        eprintln!("note: the log has no summary (its writer was killed); read up to its last complete chunk");
    }
    for c in &l.corrupt {
        eprintln!("note: dropped corrupt {c}");
    }
    Ok((l, files))
}

/// The exit status of a report: a violated claim, else a partial span, else OK.
fn verdict(report: &bess_hil::Report) -> Result<()> {
    use bess_hil::runtime::{exit, fail};
    let bad = claims_violated(report);
    if !bad.is_empty() {
        return Err(fail(
            exit::CHECK_FAILED,
            format!("claims violated: {}", bad.join("; ")),
        ));
    }
    let c = &report.coverage;
    if !c.complete {
        return Err(fail(
            exit::PARTIAL,
            format!(
                "partial: the claims hold on ticks 0–{} of {} only ({})",
                c.ticks_covered.saturating_sub(1),
                c.ticks_planned,
                c.reason.as_deref().unwrap_or("no reason recorded")
            ),
        ));
    }
    Ok(())
}

fn replay(what: ReplayCommand) -> Result<()> {
    match what {
        ReplayCommand::Report { log, json } => {
            let (l, files) = open_log(&log)?;
            let report = bess_hil::replay::report(&l, &files)?;
            println!("{report}");
            write_json(json, &report)?;
            verdict(&report)?;
        }
        ReplayCommand::Verify { log } => {
            let (l, _) = open_log(&log)?;
            let v = bess_hil::offline::verify::verify(&l)?;
            match v.divergence {
                None => println!(
                    "{} agent-steps identical ({} not verifiable: inputs missing from the log)",
                    v.identical, v.unverifiable
                ),
                Some(d) => {
                    return Err(bess_hil::runtime::fail(
                        bess_hil::runtime::exit::CHECK_FAILED,
                        format!(
                            "first divergence: {d} ({} agent-steps identical before it)",
                            v.identical
                        ),
                    ))
                }
            }
        }
        ReplayCommand::Plot { log, out } => {
            let (l, files) = open_log(&log)?;
            let (report, trace) = bess_hil::replay::replay(&l, &files, Some(4000))?;
            let trace = trace.ok_or_else(|| anyhow::anyhow!("no trace"))?;
            let title = format!(
                "{} ({}, {} batteries)",
                report.scenario,
                l.run_info("mode").unwrap_or("?"),
                report.batteries
            );
            for f in bess_hil::offline::plot::plot(&trace, &title, &out)? {
                println!("{}", f.display());
            }
        }
        ReplayCommand::Export { log, csv } => {
            let (l, _) = open_log(&log)?;
            let written = bess_hil::offline::export::export(&l, &csv)?;
            if written.is_empty() {
                anyhow::bail!("the log holds no messages: nothing to export");
            }
            for (f, rows) in written {
                println!("{} ({rows} rows)", f.display());
            }
        }
        ReplayCommand::Play {
            log,
            speed,
            max,
            run_id,
            exclude,
            lead_in_s,
        } => {
            let (l, _) = open_log(&log)?;
            if !(speed.is_finite() && speed > 0.0) {
                anyhow::bail!("--speed {speed}: must be a positive number");
            }
            let stats = bess_hil::offline::play::play(
                &l,
                &bess_hil::offline::play::PlayOptions {
                    run_id: &run_id,
                    speed: (!max).then_some(speed),
                    exclude: &exclude,
                    lead_in: std::time::Duration::from_secs_f64(lead_in_s.max(0.0)),
                },
            )?;
            println!(
                "played {} samples ({} left out) in {:.2} s; the log spans {:.2} s",
                stats.published, stats.skipped, stats.wall_s, stats.recorded_s
            );
            // Our ports are gone; the namespace's last files go with its last user.
            let still_used = bess_hil::replay::scenario_of(&l)
                .ok()
                .and_then(|v| {
                    bess_hil::ipc::Namespace::new(&run_id, v.len(), v.scenario.time.tick_rate_hz)
                        .ok()
                })
                .is_some_and(|ns| ns.has_live_nodes());
            if !still_used {
                bess_hil::ipc::remove_namespace_files(&run_id);
            }
        }
    }
    Ok(())
}

fn write_json<T: serde::Serialize>(out: Option<PathBuf>, value: &T) -> Result<()> {
    if let Some(out) = out {
        bess_hil::files::write_json(&out, value)?;
    }
    Ok(())
}

fn baseline(what: BaselineCommand) -> Result<()> {
    use bess_hil::runtime::{baseline, controls::Controls};
    match what {
        BaselineCommand::Sleep {
            rate_hz,
            seconds,
            controls,
            json,
        } => {
            if !(rate_hz > 0.0 && rate_hz <= 100_000.0 && seconds > 0.0) {
                anyhow::bail!("--rate-hz {rate_hz} --seconds {seconds}: need 0 < rate ≤ 100 kHz and a positive duration");
            }
            let granted = controls.over(Controls::default()).apply("baseline");
            let f = baseline::sleep_loop(rate_hz, seconds);
            println!(
                "bare clock_nanosleep loop at {rate_hz} Hz for {seconds} s ({}): lateness p50 {:.1} µs, p99 {:.1} µs, p99.9 {:.1} µs, max {:.1} µs; {} misses ({:.4} %)",
                granted.describe(),
                f.lateness.p50,
                f.lateness.p99,
                f.lateness.p999,
                f.lateness.max,
                f.misses,
                100.0 * f.miss_rate
            );
            write_json(json, &f)?;
        }
        BaselineCommand::Pingpong {
            peers,
            rounds,
            ping_cpu,
            pong_cpu,
            fifo,
            json,
        } => {
            if peers == 0 || peers > 64 || rounds == 0 {
                anyhow::bail!(
                    "--peers {peers} --rounds {rounds}: need 1..=64 peers and at least one round"
                );
            }
            let run_id = format!("pp{}", std::process::id());
            let me = std::env::current_exe().context("locating bess-hil")?;
            let mut children = Vec::new();
            // Every path out of here stops the peers and removes the namespace's files.
            let result = (|| -> Result<(baseline::PingFigures, String)> {
                for id in 0..peers {
                    let mut c = std::process::Command::new(&me);
                    c.args(["baseline", "pong", "--run-id", &run_id])
                        .args(["--id", &id.to_string(), "--peers", &peers.to_string()])
                        .args(["--rounds", &rounds.to_string()])
                        .stdout(std::process::Stdio::piped());
                    if let Some(cpu) = pong_cpu {
                        c.args(["--cpu", &cpu.to_string()]);
                    }
                    if let Some(p) = fifo {
                        c.args(["--fifo", &(p - 1).to_string()]);
                    }
                    children.push(c.spawn().context("starting a pong peer")?);
                }
                for c in children.iter_mut() {
                    use std::io::BufRead;
                    let mut line = String::new();
                    if let Some(out) = c.stdout.take() {
                        let _ = std::io::BufReader::new(out).read_line(&mut line);
                    }
                    if !line.contains("ready") {
                        anyhow::bail!("a pong peer did not start");
                    }
                }
                let granted = Controls {
                    cpu: ping_cpu,
                    fifo_priority: fifo,
                    ..Default::default()
                }
                .apply("pingpong");
                Ok((baseline::ping(&run_id, peers, rounds)?, granted.describe()))
            })();
            for mut c in children {
                let _ = c.kill();
                let _ = c.wait();
            }
            bess_hil::ipc::remove_namespace_files(&run_id);
            let ((p, rounds_per_s), granted) = result?;
            println!(
                "raw iceoryx2 ping-pong, {peers} peer(s), {rounds} rounds ({granted}): round trip p50 {:.1} µs, p99 {:.1} µs, p99.9 {:.1} µs, max {:.1} µs; {rounds_per_s:.0} rounds/s",
                p.p50_us,
                p.p99_us,
                p.p999_us,
                p.max_us
            );
            let mut v = serde_json::to_value(bess_hil::timing::PercentilesUs::from(p))?;
            v["rounds_per_s"] = serde_json::json!(rounds_per_s);
            write_json(json, &v)?;
        }
        BaselineCommand::Flood {
            scenario,
            run_id,
            rate_hz,
            seconds,
        } => {
            if !(rate_hz > 0.0 && rate_hz <= 100_000.0 && seconds > 0.0) {
                anyhow::bail!("--rate-hz {rate_hz} --seconds {seconds}: need 0 < rate ≤ 100 kHz and a positive duration");
            }
            let v = load(&scenario)?;
            let t0 = std::time::Instant::now();
            let sent = baseline::flood(&v, &run_id, rate_hz, seconds)?;
            let wall = t0.elapsed().as_secs_f64();
            println!(
                "flooded {sent} samples in {wall:.2} s ({:.0} samples/s)",
                sent as f64 / wall
            );
        }
        BaselineCommand::Pong {
            run_id,
            id,
            peers,
            rounds,
            cpu,
            fifo,
        } => {
            bess_hil::ipc::die_with_parent();
            Controls {
                cpu,
                fifo_priority: fifo,
                ..Default::default()
            }
            .apply("pong");
            baseline::pong(&run_id, id, peers, rounds)?;
        }
    }
    Ok(())
}

/// The paper's five cases, each run in lockstep with its log, then plotted.
const PAPER_CASES: [&str; 5] = [
    "case1-event",
    "case2-baseline",
    "case3-plug-and-play",
    "case4-12-bess",
    "case5-self-trigger",
];

fn figures(out: &Path) -> Result<()> {
    for case in PAPER_CASES {
        let path = resolve(case)?;
        let v = bess_config::load(&path)?;
        let dir = out.join(case);
        eprintln!("{case}: running in lockstep, recorded to {}", dir.display());
        let outcome = bess_hil::runtime::launcher::run(
            &v,
            bess_hil::runtime::launcher::RunOptions {
                scenario_path: &path,
                mode: bess_hil::runtime::Mode::Lockstep,
                policy: bess_hil::runtime::plant::OverrunPolicy::Skip,
                out: dir.clone(),
                run_id: Some(format!("fig{}", &case[4..5])),
                controls: Default::default(),
                record: true,
                segments: Default::default(),
                supervision: v.scenario.supervision,
                on_recorder_failure: Default::default(),
                require_space: false,
            },
        )?;
        if outcome.code != bess_hil::runtime::exit::OK {
            return Err(bess_hil::runtime::fail(
                outcome.code,
                format!("{case}: {}", outcome.message.unwrap_or_default()),
            ));
        }
        let report = outcome.report;
        let (log, files) = bess_hil::replay::load(&[dir.join("run.mcap")])?;
        let (_, trace) = bess_hil::replay::replay(&log, &files, Some(4000))?;
        let trace = trace.ok_or_else(|| anyhow::anyhow!("no trace"))?;
        let title = format!("{case} ({} batteries, from its log)", report.batteries);
        let drawn = bess_hil::offline::plot::plot(&trace, &title, &dir.join("figures"))?;
        println!(
            "{case}: {} figures in {}",
            drawn.len(),
            dir.join("figures").display()
        );
    }
    Ok(())
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Check { scenario } => {
            let v = load(&scenario)?;
            let s = &v.scenario;
            println!("{}: valid", s.name);
            println!("  batteries        {}", v.len());
            println!(
                "  edges            {} {:?}",
                s.graph.edges.len(),
                s.graph.edges
            );
            println!("  diameter         {}", v.diameter);
            println!("  λmax(L)          {:.6}", v.laplacian_max_eigenvalue);
            println!(
                "  step             {} h (limit {:.3e} h), {} ticks",
                s.time.step,
                v.step_limit,
                s.time.ticks()
            );
            println!(
                "  real time        {} Hz → real-time factor {:.1}× ({} s of sim time per wall second)",
                s.time.tick_rate_hz,
                s.time.step * 3600.0 * s.time.tick_rate_hz,
                s.time.step * 3600.0 * s.time.tick_rate_hz
            );
            println!(
                "  trigger          {:?}, allocation {:?}",
                s.trigger.mode, s.allocation.rule
            );
        }
        Command::Run {
            scenario,
            mode,
            policy,
            out,
            json,
            run_id,
            controls,
            no_record,
            segments,
            supervision,
            tick_rate_hz,
            ticks,
            max_miss_rate,
            max_p99_lateness_us,
        } => {
            let mut path = resolve(&scenario)?;
            let mut v = bess_config::load(&path)?;
            if tick_rate_hz.is_some() || ticks.is_some() {
                // The processes read the scenario file: they get the changed one.
                (v, path) = with_overrides(v, &path, tick_rate_hz, ticks, &out)?;
            }
            let gates = bess_hil::timing::Gates {
                max_miss_rate,
                max_p99_lateness_us,
            };
            gates.check_values()?;
            let outcome = bess_hil::runtime::launcher::run(
                &v,
                bess_hil::runtime::launcher::RunOptions {
                    scenario_path: &path,
                    mode,
                    policy,
                    out,
                    run_id,
                    controls,
                    record: !no_record,
                    segments,
                    supervision: supervision.over(v.scenario.supervision)?,
                    on_recorder_failure: supervision.on_recorder_failure,
                    require_space: supervision.require_space,
                },
            )?;
            let report = outcome.report;
            println!("{report}");
            if let Some(s) = &report.schedulability {
                println!("{s}");
            }
            if let Some(t) = &report.timing {
                println!("real-time controls in force: {}", t.controls.join("; "));
                for d in &t.agent_deaths {
                    println!("unplanned: {d}");
                }
            }
            if let Err(e) = write_json(json, &report) {
                eprintln!("warning: {e:#}");
            }
            if outcome.code != bess_hil::runtime::exit::OK {
                let bad = claims_violated(&report);
                let also = if bad.is_empty() {
                    String::new()
                } else {
                    format!("; claims violated on what was measured: {}", bad.join("; "))
                };
                return Err(bess_hil::runtime::fail(
                    outcome.code,
                    format!("{}{also}", outcome.message.unwrap_or_default()),
                ));
            }
            verdict(&report)?;
            if let Some(t) = &report.timing {
                gates.check(t)?;
            }
        }
        Command::Recover { input, output } => {
            // Salvage: every chunk that passes its CRC check, nothing that does not.
            let log = bess_recorder::Log::read_file_with(
                &input,
                bess_recorder::ReadOptions { skip_corrupt: true },
            )?;
            for c in &log.corrupt {
                eprintln!("dropped corrupt {c}");
            }
            if let Some(at) = log.truncated_at {
                eprintln!(
                    "{} ends early: {} of {} bytes were readable",
                    input.display(),
                    at,
                    log.bytes
                );
            }
            if log.complete && log.corrupt.is_empty() {
                eprintln!(
                    "note: {} is already complete; rewriting it anyway",
                    input.display()
                );
            }
            log.write_to(&output)
                .with_context(|| format!("writing {}", output.display()))?;
            println!(
                "recovered {} messages on {} channels ({} chunks; {} corrupt chunks or records dropped), {} metadata records, {} attachments into {}",
                log.messages.len(),
                log.channels.len(),
                log.chunks,
                log.corrupt.len(),
                log.metadata.len(),
                log.attachments.len(),
                output.display()
            );
        }
        Command::Figures { out } => figures(&out)?,
        Command::Baseline { what } => baseline(what)?,
        Command::Timing {
            log,
            json,
            max_miss_rate,
            max_p99_lateness_us,
        } => {
            let gates = bess_hil::timing::Gates {
                max_miss_rate,
                max_p99_lateness_us,
            };
            gates.check_values()?;
            let (l, _) = open_log(&log)?;
            let s = bess_hil::schedulability::from_log(&l)?;
            println!("{s}");
            if let Some(out) = json {
                bess_hil::files::write_json(&out, &s)?;
            }
            gates.check_schedulability(&s)?;
        }
        Command::Replay { what } => replay(what)?,
        Command::Sim {
            scenario,
            json,
            messages,
            quiet,
        } => {
            let v = load(&scenario)?;
            let bar = if quiet {
                indicatif::ProgressBar::hidden()
            } else {
                indicatif::ProgressBar::new(v.scenario.time.ticks()).with_style(
                    indicatif::ProgressStyle::with_template(
                        "{spinner} sim {bar:40} {pos}/{len} ticks ({eta})",
                    )
                    .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
                )
            };
            let (report, log) =
                bess_hil::simulate_logged(&v, messages.is_some(), |done, _| bar.set_position(done));
            bar.finish_and_clear();
            if let Some(out) = messages {
                bess_hil::files::write_atomic(
                    &out,
                    bess_hil::messages_csv(&log, v.scenario.time.step),
                )?;
            }
            println!("{report}");
            if let Some(out) = json {
                bess_hil::files::write_json(&out, &report)?;
            }
        }
    }
    Ok(())
}
