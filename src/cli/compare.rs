//! `bess-hil compare`: one scenario under the continuous law, the ideal trigger,
//! the certified protocol, the exchange protocol and the node stand-in, in process;
//! one table, one figure, and the rows as JSON.

use super::*;

#[derive(clap::Args)]
pub struct Args {
    /// Scenario file or built-in name (its trigger block is replaced per variant).
    pub scenario: String,
    /// Output directory: compare.png, compare.svg and compare.json.
    #[arg(long, default_value = "out/compare")]
    pub out: PathBuf,
    /// Hide the progress bar.
    #[arg(long)]
    pub quiet: bool,
}

pub fn run(a: Args) -> Result<()> {
    let v = load(&a.scenario)?;
    let total = v.scenario.time.ticks() * bess_hil::compare::Variant::ALL.len() as u64;
    let bar = if a.quiet {
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::new(total).with_style(
            indicatif::ProgressStyle::with_template(
                "{spinner} compare {bar:40} {pos}/{len} ticks of 5 variants ({eta})",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        )
    };
    let c = bess_hil::compare::compare(&v, &|ticks| bar.inc(ticks))?;
    bar.finish_and_clear();
    print!("{c}");
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    bess_run::run_dir::write_json(&a.out.join("compare.json"), &c)?;
    let files = bess_hil::compare::figure::draw(&c, &a.out)?;
    let names: Vec<String> = files.iter().map(|p| p.display().to_string()).collect();
    println!(
        "wrote {} and {}",
        a.out.join("compare.json").display(),
        names.join(", ")
    );
    Ok(())
}
