//! Which program runs each battery's agent: our `bess-agent`, or an external
//! program named by the scenario (`[[battery]] agent = { program, args }`) or by
//! `--agent-program ID=COMMAND`. An external program gets the contract's arguments
//! (`--scenario … --id … --run-id … --mode …`, after its own) and, in the
//! environment variable [`CONTRACT_ENV`], the path of a JSON file with everything
//! it must open and how (agent/CONTRACT.md).

pub use crate::report::AgentRun;
use anyhow::{anyhow, Context, Result};
use bess_bus::Namespace;
use bess_config::{AgentProgram, ValidScenario};
use bess_run::{Mode, RunArgs};
use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::Command;

/// How long an agent waits for a measurement before it exits 3: longer than the
/// plant's agent deadline (5 s), which a hung agent holds a lockstep plant for.
pub const PLANT_DEADLINE_S: f64 = 10.0;

/// The environment variable holding the path of an external agent's contract file.
pub const CONTRACT_ENV: &str = "BESS_AGENT_CONTRACT";

/// How to start one battery's agent.
#[derive(Debug, Clone)]
pub struct AgentLaunch {
    pub battery: u32,
    pub program: PathBuf,
    pub args: Vec<String>,
    pub external: bool,
    /// Where the program was named: a scenario's program runs in the scenario
    /// file's folder (so its relative paths, the program's and its arguments',
    /// mean what they mean next to the scenario, as a csv load's do); one from
    /// `--agent-program` runs where bess-hil was started.
    pub origin: Origin,
}

/// Where an external agent program was named.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Origin {
    /// `bess-agent` (ours).
    Builtin,
    /// `--agent-program ID=COMMAND`: relative to the working directory.
    Flag,
    /// `[[battery]] agent = { program, args }`: relative to this folder, the scenario's.
    Scenario(PathBuf),
}

impl Origin {
    /// The folder the program runs in (`None`: the launcher's own).
    pub fn dir(&self) -> Option<&Path> {
        match self {
            Origin::Scenario(d) => Some(d),
            _ => None,
        }
    }
    fn says(&self) -> String {
        match self {
            Origin::Builtin => "built in".into(),
            Origin::Flag => "from --agent-program".into(),
            Origin::Scenario(d) => format!(
                "from the scenario's [[battery]] agent, relative to its folder {}",
                d.display()
            ),
        }
    }
}

impl AgentLaunch {
    /// What the launcher calls this battery's process in its messages and the
    /// report's failure, supervision and CPU lines: `bess-agent 2`, or an
    /// external program under its own name, `python3 my_agent.py (battery 2)`.
    pub fn process_name(&self) -> String {
        if !self.external {
            return format!("bess-agent {}", self.battery);
        }
        let short = |p: &str| {
            Path::new(p)
                .file_name()
                .map_or(p.to_string(), |n| n.to_string_lossy().into_owned())
        };
        let mut words = vec![short(&self.program.to_string_lossy())];
        words.extend(
            self.args
                .iter()
                .filter(|a| !a.starts_with('-'))
                .take(1)
                .map(|a| short(a)),
        );
        format!("{} (battery {})", words.join(" "), self.battery)
    }

    pub fn run(&self) -> AgentRun {
        let mut program = self.program.display().to_string();
        for a in &self.args {
            program.push(' ');
            program.push_str(a);
        }
        if !self.external {
            program = "bess-agent".into();
        }
        AgentRun {
            battery: self.battery,
            program,
            external: self.external,
            process: self.process_name(),
        }
    }
}

/// `ID=COMMAND` (the command split on whitespace: program, then its arguments).
pub fn parse_override(s: &str) -> Result<(u32, AgentProgram), String> {
    let (id, command) = s
        .split_once('=')
        .ok_or_else(|| format!("{s:?}: expected ID=COMMAND, e.g. 2=python3 my_agent.py"))?;
    let id: u32 = id
        .trim()
        .parse()
        .map_err(|_| format!("{s:?}: {id:?} is not a battery id"))?;
    let mut words = command.split_whitespace().map(String::from);
    let program = words
        .next()
        .ok_or_else(|| format!("{s:?}: no program after `=`"))?;
    Ok((
        id,
        AgentProgram {
            program,
            args: words.collect(),
        },
    ))
}

/// One launch per battery (file order): the override, else the scenario's
/// program, else `bess_agent`. A scenario's program runs in `scenario_folder`
/// (its relative paths mean what they mean next to the scenario file); a flag's
/// in the working directory.
pub fn plan(
    v: &ValidScenario,
    scenario_folder: &Path,
    bess_agent: &Path,
    overrides: &[(u32, AgentProgram)],
) -> Result<Vec<AgentLaunch>> {
    for (id, _) in overrides {
        if v.index_of(*id).is_none() {
            return Err(anyhow!(
                "--agent-program {id}=…: the scenario has no battery {id} (ids: {:?})",
                v.ids
            ));
        }
    }
    let folder = if scenario_folder.as_os_str().is_empty() {
        Path::new(".")
    } else {
        scenario_folder
    };
    let base = std::path::absolute(folder).context("the scenario's folder")?;
    Ok(v.scenario
        .batteries
        .iter()
        .map(|b| {
            let chosen = overrides
                .iter()
                .rev()
                .find(|(id, _)| *id == b.id)
                .map(|(_, p)| (p, Origin::Flag))
                .or_else(|| {
                    b.agent
                        .as_ref()
                        .map(|p| (p, Origin::Scenario(base.clone())))
                });
            match chosen {
                Some((p, origin)) => AgentLaunch {
                    battery: b.id,
                    program: PathBuf::from(&p.program),
                    args: p.args.clone(),
                    external: true,
                    origin,
                },
                None => AgentLaunch {
                    battery: b.id,
                    program: bess_agent.to_path_buf(),
                    args: Vec::new(),
                    external: false,
                    origin: Origin::Builtin,
                },
            }
        })
        .collect())
}

/// An argument that names a file: not a flag, and with a `/` or a file
/// extension of letters (`agent.py`, `../x/y`; not `0.5` or `-v`).
fn looks_like_a_file(arg: &str) -> bool {
    !arg.starts_with('-')
        && (arg.contains('/')
            || Path::new(arg)
                .extension()
                .is_some_and(|e| e.to_string_lossy().chars().all(|c| c.is_ascii_alphabetic())))
}

impl AgentLaunch {
    /// The program's file: a name without `/` looked up on `PATH`, a relative
    /// path against the folder it runs in. An error names the battery, the
    /// program, where it was looked for and where it was named.
    pub fn locate(&self) -> Result<PathBuf> {
        let shown = self.program.display();
        if !self.program.to_string_lossy().contains('/') {
            let path = std::env::var_os("PATH").unwrap_or_default();
            return std::env::split_paths(&path)
                .map(|d| d.join(&self.program))
                .find(|f| f.is_file())
                .ok_or_else(|| {
                    anyhow!(
                        "battery {}'s agent program `{shown}` was not found on PATH ({})",
                        self.battery,
                        self.origin.says()
                    )
                });
        }
        let file = std::path::absolute(self.program_path()).unwrap_or_else(|_| self.program_path());
        if file.is_file() {
            Ok(file)
        } else {
            Err(anyhow!(
                "battery {}'s agent program `{shown}` was not found: there is no file {} ({})",
                self.battery,
                file.display(),
                self.origin.says()
            ))
        }
    }

    /// The program as it is started: a relative path made absolute against the
    /// folder it runs in (a name without `/` stays a name, for `PATH`).
    pub fn program_path(&self) -> PathBuf {
        match self.origin.dir() {
            Some(d)
                if self.program.is_relative() && self.program.to_string_lossy().contains('/') =>
            {
                d.join(&self.program)
            }
            _ => self.program.clone(),
        }
    }

    /// Arguments that look like files (see [`looks_like_a_file`]) and are not
    /// there, each with where it was looked for: a warning, since an argument
    /// may only look like a file.
    pub fn missing_arguments(&self) -> Vec<String> {
        let dir = self
            .origin
            .dir()
            .map_or(PathBuf::from("."), Path::to_path_buf);
        self.args
            .iter()
            .filter(|a| looks_like_a_file(a))
            .filter(|a| !dir.join(a).exists())
            .map(|a| {
                format!(
                    "battery {}'s agent argument `{a}` names no file: there is no {} ({})",
                    self.battery,
                    dir.join(a).display(),
                    self.origin.says()
                )
            })
            .collect()
    }
}

/// Every external program of `launches` can be found (the first that cannot is
/// the error); arguments that look like missing files are returned as warnings.
pub fn check_programs(launches: &[AgentLaunch]) -> Result<Vec<String>> {
    let mut warnings = Vec::new();
    for l in launches.iter().filter(|l| l.external) {
        l.locate()?;
        warnings.extend(l.missing_arguments());
    }
    Ok(warnings)
}

/// The command line of battery `id`'s agent in run `run`: the contract's
/// arguments (scenario, id, run id, mode) through [`command`]. The one place they
/// are spelled: the launcher's first starts, its respawns, `bess-hil host` and
/// `bess-hil conformance`.
pub fn for_battery(
    launch: &AgentLaunch,
    controls: &[String],
    run: &RunArgs,
    id: u32,
    contract_file: Option<&Path>,
) -> Command {
    // A scenario's program runs in the scenario's folder: the path must not
    // depend on where it runs.
    let run = RunArgs {
        scenario: std::path::absolute(&run.scenario).unwrap_or_else(|_| run.scenario.clone()),
        ..run.clone()
    };
    // In the contract's order (agent/CONTRACT.md): --scenario FILE --id N
    // --run-id RUN --mode MODE.
    let mut contract_args = run.to_args();
    contract_args.splice(2..2, ["--id".into(), id.to_string().into()]);
    command(launch, controls, &contract_args, contract_file)
}

/// The command for one launch: `bess-agent` with the real-time flags, or the
/// external program with its own arguments and the contract file.
fn command(
    launch: &AgentLaunch,
    controls: &[String],
    contract_args: &[OsString],
    contract_file: Option<&Path>,
) -> Command {
    let mut c = Command::new(launch.program_path());
    if launch.external {
        c.args(&launch.args);
        if let Some(dir) = launch.origin.dir() {
            c.current_dir(dir);
        }
        if let Some(f) = contract_file {
            c.env(
                CONTRACT_ENV,
                std::path::absolute(f).unwrap_or_else(|_| f.to_path_buf()),
            );
        }
    } else {
        c.args(controls);
    }
    c.args(contract_args);
    c
}

/// Writes battery `id`'s contract file into `dir`: the run's iceoryx2 prefix, the
/// node name, every service it opens with its QoS, the layouts, the timing.
pub fn write_contract(
    v: &ValidScenario,
    ns: &Namespace,
    id: u32,
    mode: Mode,
    dir: &Path,
) -> Result<PathBuf> {
    let neighbours: Vec<u32> = v
        .index_of(id)
        .map(|i| v.graph.neighbours(i).iter().map(|&j| v.ids[j]).collect())
        .unwrap_or_default();
    let contract = serde_json::json!({
        "contract": "bess-hil agent contract 1 (agent/CONTRACT.md)",
        "battery": id,
        "run_id": ns.run_id,
        "iceoryx2_prefix": format!("bess_{}_", ns.run_id),
        "node_name": format!("bess_agent_{id}"),
        "mode": mode.as_str(),
        "batteries": v.len(),
        "neighbours": neighbours,
        "tick_rate_hz": v.scenario.time.tick_rate_hz,
        "step_h": v.scenario.time.step,
        "ticks": v.scenario.time.ticks(),
        "plant_deadline_s": PLANT_DEADLINE_S,
        "subscriber_expired_connection_buffer": 4,
        "services": ns.agent_qos(id),
        "layouts": bess_agent_wire::contract::layouts(),
    });
    let path = dir.join(format!("agent-{id}-contract.json"));
    bess_run::run_dir::write_json(&path, &contract)
        .with_context(|| format!("writing the contract of agent {id}"))?;
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overrides_parse_into_a_program_and_its_arguments() {
        let (id, p) =
            parse_override("2=python3 agent/python/examples/no_cooperation.py -v").expect("parses");
        assert_eq!(id, 2);
        assert_eq!(p.program, "python3");
        assert_eq!(
            p.args,
            vec!["agent/python/examples/no_cooperation.py", "-v"]
        );
        assert!(parse_override("python3").is_err());
        assert!(parse_override("x=python3").is_err());
        assert!(parse_override("2=").is_err());
    }

    #[test]
    fn an_agent_gets_the_contract_arguments_in_the_contracts_order() {
        let launch = AgentLaunch {
            battery: 2,
            program: "python3".into(),
            args: vec!["agent.py".into()],
            external: true,
            origin: Origin::Flag,
        };
        let run = RunArgs {
            scenario: "/s/scenario.toml".into(),
            run_id: "r7".into(),
            mode: Mode::Lockstep,
        };
        let c = for_battery(&launch, &["--cpu".into(), "1".into()], &run, 2, None);
        let argv: Vec<_> = c
            .get_args()
            .map(|a| a.to_string_lossy().into_owned())
            .collect();
        let want = "agent.py --scenario /s/scenario.toml --id 2 --run-id r7 --mode lockstep";
        assert_eq!(argv.join(" "), want);
    }
}
