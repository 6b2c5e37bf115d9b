//! What every process of a run shares besides messages: its [`exit`] codes, the
//! [`Mode`] and [`OverrunPolicy`] (one spelling each, for flags, JSON and logs),
//! clocks, real-time controls, and every libc call ([`sys`]).

pub mod clock;
pub mod controls;
pub mod sys;

use serde::{Deserialize, Serialize};

/// How the plant paces ticks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Mode {
    /// Tick on absolute deadlines at the scenario's `tick_rate_hz`; apply the latest
    /// setpoint each agent delivered; count late ones.
    Realtime,
    /// Wait for every live agent's setpoint of tick k before computing tick k+1, as
    /// fast as possible: bit-identical to `bess-hil sim`.
    Lockstep,
}

/// What the plant does after it overran a deadline.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum OverrunPolicy {
    /// Run the late ticks back to back until the schedule is caught up.
    CatchUp,
    /// Move the next deadline to the next grid point after now.
    Skip,
}

impl Mode {
    pub fn as_str(self) -> &'static str {
        match self {
            Mode::Realtime => "realtime",
            Mode::Lockstep => "lockstep",
        }
    }
}

impl OverrunPolicy {
    pub fn as_str(self) -> &'static str {
        match self {
            OverrunPolicy::CatchUp => "catch-up",
            OverrunPolicy::Skip => "skip",
        }
    }
}

impl std::fmt::Display for Mode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::fmt::Display for OverrunPolicy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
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

    /// What a code means, for messages about a child's exit ("" if not ours).
    pub fn meaning(code: u8) -> &'static str {
        match code {
            OK => "ok",
            CHECK_FAILED => "check failed",
            ERROR => "error",
            PLANT_LOST => "lost the plant",
            AGENT_LOST => "lost an agent",
            TERMINATED => "terminated",
            TIMING => "timing gate missed",
            PARTIAL => "partial",
            PROCESS_FAILED => "a process failed",
            _ => "",
        }
    }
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The spelling clap accepts and prints for a value.
    fn spelling<T: clap::ValueEnum>(v: &T) -> String {
        v.to_possible_value()
            .map(|p| p.get_name().to_string())
            .unwrap_or_default()
    }

    #[test]
    fn one_spelling_for_flags_json_and_logs() {
        for m in [Mode::Realtime, Mode::Lockstep] {
            assert_eq!(spelling(&m), m.as_str());
            let json = serde_json::to_string(&m).unwrap_or_default();
            assert_eq!(json, format!("\"{}\"", m.as_str()));
        }
        for p in [OverrunPolicy::CatchUp, OverrunPolicy::Skip] {
            assert_eq!(spelling(&p), p.as_str());
            let json = serde_json::to_string(&p).unwrap_or_default();
            assert_eq!(json, format!("\"{}\"", p.as_str()));
            let back: OverrunPolicy = serde_json::from_str(&json).expect("parses back");
            assert_eq!(back, p);
        }
    }
}
