//! `bess-hil`: the command-line front end. Thin: parses arguments, loads and
//! validates scenarios, calls the library, prints.

mod cli;

use clap::Parser;

fn main() -> std::process::ExitCode {
    // Output piped into `head` ends quietly, as in any Unix tool.
    // SAFETY: restoring the default disposition of SIGPIPE before any thread starts.
    bess_bus::process::sys::default_sigpipe();
    match cli::dispatch(cli::Cli::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::from(bess_bus::code_of(&e))
        }
    }
}
