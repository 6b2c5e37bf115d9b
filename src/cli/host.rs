//! `bess-hil host`: one host of a run that spans hosts — its bridge and its
//! agents — started on that machine beside `bess-hil run --hosts` on the plant's.

use super::*;

#[derive(clap::Args)]
pub struct Args {
    /// This host's name in the hosts file.
    pub name: String,
    /// The hosts file (the same on every host).
    #[arg(long, value_name = "FILE")]
    pub hosts: PathBuf,
    /// The scenario file or built-in name the run plays (the same on every host).
    #[arg(long)]
    pub scenario: String,
    /// The run's id, as given to `bess-hil run --run-id` on the plant's host.
    #[arg(long)]
    pub run_id: String,
    /// The run's mode, as on the plant's host.
    #[arg(long, value_enum, default_value = "realtime")]
    pub mode: bess_run::Mode,
    /// What this host does when one of its agents exits unplanned (the plant's
    /// host decides for its own agents with the same flags of `bess-hil run`).
    #[command(flatten)]
    pub supervision: bess_hil::launch::SupervisionArgs,
    /// Run battery ID's agent on this host as an external program (agent/CONTRACT.md),
    /// e.g. `3="python3 /path/to/agent.py"`; repeatable. Only this host's batteries.
    #[arg(long, value_name = "ID=COMMAND", value_parser = bess_hil::launch::agents::parse_override)]
    pub agent_program: Vec<(u32, bess_config::AgentProgram)>,
}

pub fn run(a: Args) -> Result<()> {
    let (v, source) = bess_hil::scenarios::load(&a.scenario)?;
    let scratch = std::env::temp_dir().join(format!("bess-host-{}", std::process::id()));
    let hosts = bess_hil::launch::hosts::Hosts::load(&a.hosts, &v)?;
    let supervision = a.supervision.over(v.scenario.supervision)?;
    let code = bess_hil::scenarios::as_file(&source, &scratch).and_then(|path| {
        std::fs::create_dir_all(&scratch)
            .with_context(|| format!("creating {}", scratch.display()))?;
        let here = bess_hil::launch::hosts::Here {
            name: &a.name,
            run_id: &a.run_id,
            mode: a.mode,
            supervision,
            agent_programs: &a.agent_program,
            scratch: &scratch,
        };
        bess_hil::launch::hosts::run_host(&v, &path, &hosts, here)
    });
    let _ = std::fs::remove_dir_all(&scratch);
    match code? {
        bess_run::exit::OK => Ok(()),
        code => Err(bess_run::fail(
            code,
            format!("host {} did not end cleanly (exit {code})", a.name),
        )),
    }
}
