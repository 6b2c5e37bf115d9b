//! `bess-hil`: the command-line front end. Thin: parses arguments, loads and
//! validates scenarios, calls the library, prints.

mod cli;

use clap::Parser;

fn main() -> std::process::ExitCode {
    // Output piped into `head` ends quietly, as in any Unix tool.
    // SAFETY: restoring the default disposition of SIGPIPE before any thread starts.
    bess_run::process::sys::default_sigpipe();
    match cli::dispatch(cli::Cli::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            // An empty message: the command has said it (a run's verdict line).
            let said = e
                .downcast_ref::<bess_run::Exit>()
                .is_some_and(|x| x.message.is_empty());
            if !said {
                eprintln!("error: {e:#}");
            }
            std::process::ExitCode::from(bess_run::code_of(&e))
        }
    }
}
