//! The process shells of a multi-process run: [`agent`] (one per battery),
//! [`plant`] (the emulator that owns time) and [`launcher`] (`bess-hil run`). They
//! wire the pure agent and plant logic to iceoryx2 ([`crate::ipc`]) and clocks,
//! and change none of its math.

pub mod agent;
pub mod baseline;
pub mod clock;
pub mod controls;
pub mod launcher;
pub mod plant;
pub mod recorder;
pub mod supervisor;

/// How the plant paces ticks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// Tick on absolute deadlines at the scenario's `tick_rate_hz`; apply the latest
    /// setpoint each agent delivered; count late ones.
    Realtime,
    /// Wait for every live agent's setpoint of tick k before computing tick k+1, as
    /// fast as possible: bit-identical to `bess-hil sim`.
    Lockstep,
}

/// Exit codes of every bess-hil binary (the README's table is this list).
pub mod exit {
    pub const OK: u8 = 0;
    /// A check failed: a claim of the paper is violated in the run or the log
    /// (funnel left, non-finite values), or `replay verify` found a divergence.
    pub const CHECK_FAILED: u8 = 1;
    /// Bad input or an iceoryx2 failure.
    pub const ERROR: u8 = 2;
    /// Agent: the plant stopped sending measurements within the deadline.
    pub const PLANT_LOST: u8 = 3;
    /// Plant: an agent stopped answering (lockstep) within the deadline.
    pub const AGENT_LOST: u8 = 4;
    /// Terminated by SIGINT/SIGTERM.
    pub const TERMINATED: u8 = 5;
    /// The run completed but missed a timing gate (`--max-miss-rate`, `--max-p99-lateness-us`).
    pub const TIMING: u8 = 6;
    /// The claims hold on what was measured, but that is only part of the scenario:
    /// a log that ends early, has gaps or dropped corrupt chunks, or a run stopped
    /// before its last tick.
    pub const PARTIAL: u8 = 7;
    /// The run completed, but a process of it crashed or failed on the way (the
    /// report lists each crash); also: the recorder failed and the run went on.
    pub const PROCESS_FAILED: u8 = 8;
}

/// An error that ends a process with a specific [`exit`] code.
#[derive(Debug, thiserror::Error)]
#[error("{message}")]
pub struct Exit {
    pub code: u8,
    pub message: String,
}

pub fn fail(code: u8, message: String) -> anyhow::Error {
    Exit { code, message }.into()
}

/// The exit code for an error: its [`Exit`] code, else [`exit::ERROR`].
pub fn code_of(e: &anyhow::Error) -> u8 {
    e.downcast_ref::<Exit>().map_or(exit::ERROR, |x| x.code)
}
