//! `bess-hil recover`: Rewrite a killed recorder's file (no summary, no index) as a complete MCAP file: every message up to the last complete chunk, indexed.

use super::*;

#[derive(clap::Args)]
pub struct Args {
    /// The damaged .mcap file.
    pub input: PathBuf,
    /// Where to write the complete file.
    pub output: PathBuf,
}

pub fn run(a: Args) -> Result<()> {
    let Args { input, output } = a;
    // Salvage: every chunk that passes its CRC check, nothing that does not.
    let mut log = bess_recorder::Log::read_file_with(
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
    // The rewritten file is complete, but what it holds still ends early.
    log.mark_recovered(&input.display().to_string());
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
    Ok(())
}
