//! `bess-hil replay …`: the offline tools on a recorded run's log.

use super::*;

pub fn replay(what: ReplayCommand) -> Result<()> {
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
            let v = bess_hil::replay::verify::verify(&l)?;
            match &v.divergence {
                None => {
                    println!("{v}");
                    // Identical is claimed only over what was re-executed.
                    if let Some(why) = v.partial() {
                        return Err(bess_run::fail(
                            bess_run::exit::PARTIAL,
                            format!("partial: {why}"),
                        ));
                    }
                }
                Some(d) => {
                    return Err(bess_run::fail(
                        bess_run::exit::CHECK_FAILED,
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
            for f in bess_hil::replay::plot::plot(&trace, &title, &out)? {
                println!("{}", f.display());
            }
        }
        ReplayCommand::Export { log, csv } => {
            let (l, _) = open_log(&log)?;
            let written = bess_hil::replay::export::export(&l, &csv)?;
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
            let stats = bess_hil::replay::play::play(
                &l,
                &bess_hil::replay::play::PlayOptions {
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
                .and_then(|v| bess_bus::Namespace::of_run(&run_id, &v).ok())
                .is_some_and(|ns| ns.has_live_nodes());
            if !still_used {
                bess_bus::remove_namespace_files(&run_id);
            }
        }
    }
    Ok(())
}
