//! `bess-hil timing`: The schedulability report of a recorded run: plant lateness percentiles and histogram, compute and idle time, overruns, late setpoints, agent compute, chain and edge latency, recorder lag, CPU per process.

use super::*;

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub log: LogArgs,
    /// Also write it as JSON to this file.
    #[arg(long, value_name = "OUT")]
    pub json: Option<PathBuf>,
    /// Fail (exit 6) if more than this fraction of ticks missed their deadline.
    #[arg(long, value_name = "FRACTION")]
    pub max_miss_rate: Option<f64>,
    /// Fail (exit 6) if the plant's p99 wake-up lateness exceeds this many µs.
    #[arg(long, value_name = "US")]
    pub max_p99_lateness_us: Option<f64>,
}

pub fn run(a: Args) -> Result<()> {
    let Args {
        log,
        json,
        max_miss_rate,
        max_p99_lateness_us,
    } = a;
    let gates = gates::Gates {
        max_miss_rate,
        max_p99_lateness_us,
    };
    gates.check_values()?;
    let (l, _) = open_log(&log)?;
    let s = bess_hil::replay::timing::from_log(&l)?;
    println!("{s}");
    if let Some(out) = json {
        bess_run::run_dir::write_json(&out, &s)?;
    }
    gates.check_schedulability(&s)?;
    if let Some(why) = &s.partial {
        return Err(bess_run::fail(
            bess_run::exit::PARTIAL,
            format!("partial: {why}"),
        ));
    }
    Ok(())
}
