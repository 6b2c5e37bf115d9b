//! `bess-hil check`: Validate a scenario and print a summary (n, edges, diameter, λmax, step limit).

use super::*;

#[derive(clap::Args)]
pub struct Args {
    /// Scenario file or built-in name.
    pub scenario: String,
}

pub fn run(a: Args) -> Result<()> {
    let Args { scenario } = a;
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
    Ok(())
}
