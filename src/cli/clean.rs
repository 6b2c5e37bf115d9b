//! `bess-hil clean`: remove what dead runs left in `/dev/shm` and `/tmp/iceoryx2`
//! (a killed launcher's shared memory stays in RAM until a reboot). A run whose
//! owner is alive, or whose iceoryx2 nodes are, is never touched; every launcher
//! start does the same reclaim on its own.

use super::*;

#[derive(clap::Args)]
pub struct Args {
    /// List what would be removed; remove nothing.
    #[arg(long)]
    pub dry_run: bool,
}

pub fn run(a: Args) -> Result<()> {
    let taken = bess_run::reclaim::reclaim(a.dry_run, "bess-hil clean");
    let verb = if a.dry_run { "would remove" } else { "removed" };
    for l in &taken {
        println!(
            "{verb} run {}: {} files, {:.1} MB",
            l.run_id,
            l.files.len(),
            l.bytes as f64 / 1e6
        );
        for f in &l.files {
            println!("  {}", f.display());
        }
    }
    for (id, why) in bess_run::reclaim::live_namespaces() {
        println!("kept run {id}: {why}");
    }
    if taken.is_empty() {
        println!("no dead run's files found");
    }
    Ok(())
}
