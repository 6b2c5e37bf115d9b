//! Which program runs each battery's agent: our `bess-agent`, or an external
//! program named by the scenario (`[[battery]] agent = { program, args }`) or by
//! `--agent-program ID=COMMAND`. An external program gets the contract's arguments
//! (`--scenario … --id … --run-id … --mode …`, after its own) and, in the
//! environment variable [`CONTRACT_ENV`], the path of a JSON file with everything
//! it must open and how (agent/CONTRACT.md).

pub use crate::report::AgentRun;
use anyhow::{anyhow, Context, Result};
use bess_bus::{Mode, Namespace};
use bess_config::{AgentProgram, ValidScenario};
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
}

impl AgentLaunch {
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
/// program, else `bess_agent`. Relative programs with a `/` are taken relative to
/// the scenario file's directory (scenario) or the working directory (flag).
pub fn plan(
    v: &ValidScenario,
    scenario_path: &Path,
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
    let base = scenario_path.parent().unwrap_or(Path::new("."));
    Ok(v.scenario
        .batteries
        .iter()
        .map(|b| {
            let chosen = overrides
                .iter()
                .rev()
                .find(|(id, _)| *id == b.id)
                .map(|(_, p)| (p, Path::new(".")))
                .or_else(|| b.agent.as_ref().map(|p| (p, base)));
            match chosen {
                Some((p, dir)) => AgentLaunch {
                    battery: b.id,
                    program: if p.program.contains('/') && Path::new(&p.program).is_relative() {
                        dir.join(&p.program)
                    } else {
                        PathBuf::from(&p.program)
                    },
                    args: p.args.clone(),
                    external: true,
                },
                None => AgentLaunch {
                    battery: b.id,
                    program: bess_agent.to_path_buf(),
                    args: Vec::new(),
                    external: false,
                },
            }
        })
        .collect())
}

/// The command line of battery `id`'s agent in run `run_id`: the contract's
/// arguments (scenario, id, run id, mode) through [`command`]. The one place they
/// are spelled: the launcher's first starts, its respawns and `bess-hil host`.
pub fn for_battery(
    launch: &AgentLaunch,
    controls: &[String],
    (scenario, id, run_id, mode): (&str, u32, &str, Mode),
    contract_file: Option<&Path>,
) -> Command {
    let id = id.to_string();
    let contract_args = [
        "--scenario",
        scenario,
        "--id",
        &id,
        "--run-id",
        run_id,
        "--mode",
        mode.as_str(),
    ];
    command(launch, controls, &contract_args, contract_file)
}

/// The command for one launch: `bess-agent` with the real-time flags, or the
/// external program with its own arguments and the contract file.
pub fn command(
    launch: &AgentLaunch,
    controls: &[String],
    contract_args: &[&str],
    contract_file: Option<&Path>,
) -> Command {
    let mut c = Command::new(&launch.program);
    if launch.external {
        c.args(&launch.args);
        if let Some(f) = contract_file {
            c.env(CONTRACT_ENV, f);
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
        "services": ns.agent_qos(v, id),
        "layouts": bess_bus::contract::layouts(),
    });
    let path = dir.join(format!("agent-{id}-contract.json"));
    bess_bus::run_dir::write_json(&path, &contract)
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
}
