//! `bess-hil figures`: the paper's five cases, recorded, and every figure from their logs.

use super::*;

/// The paper's five cases, each run in lockstep with its log, then plotted.
const PAPER_CASES: [&str; 5] = [
    "case1-event",
    "case2-baseline",
    "case3-plug-and-play",
    "case4-12-bess",
    "case5-self-trigger",
];

pub fn figures(out: &Path) -> Result<()> {
    for case in PAPER_CASES {
        let (v, source) = bess_hil::scenarios::load(case)?;
        let dir = out.join(case);
        let path = bess_hil::scenarios::as_file(&source, &dir)?;
        eprintln!("{case}: running in lockstep, recorded to {}", dir.display());
        // `figures` owns its folders: each invocation draws them anew.
        let claim = bess_hil::launch::claim::Claim::take(bess_hil::launch::claim::Request {
            what: "bess-hil figures",
            scenario_name: case,
            scenario: case,
            run_id: Some(format!("fig{}", &case[4..5])),
            out: Some(dir.clone()),
            force: true,
        })?;
        let outcome = bess_hil::launch::run(
            &v,
            bess_hil::launch::RunOptions {
                scenario_path: &path,
                scenario_folder: None,
                mode: bess_run::Mode::Lockstep,
                policy: bess_run::OverrunPolicy::Skip,
                claim,
                controls: Default::default(),
                record: true,
                segments: Default::default(),
                supervision: v.scenario.supervision,
                on_recorder_failure: Default::default(),
                require_space: false,
                agent_programs: Vec::new(),
                live: Default::default(),
                hosts: None,
            },
        )?;
        if outcome.code != bess_run::exit::OK {
            return Err(bess_run::fail(
                outcome.code,
                format!("{case}: {}", outcome.message.unwrap_or_default()),
            ));
        }
        let report = outcome.report;
        let (log, files) = bess_hil::replay::load(&[dir.join(bess_run::run_dir::LOG)])?;
        let (_, trace) = bess_hil::replay::replay(&log, &files, Some(4000))?;
        let trace = trace.ok_or_else(|| anyhow::anyhow!("no trace"))?;
        let title = format!("{case} ({} batteries, from its log)", report.batteries);
        let drawn = bess_hil::replay::plot::plot(&trace, &title, &dir.join("figures"))?;
        println!(
            "{case}: {} figures in {}",
            drawn.len(),
            dir.join("figures").display()
        );
    }
    Ok(())
}
