//! bess-hil: hardware-in-the-loop runtime for distributed BESS power allocation.
//!
//! This root crate holds what every front end shares: the deterministic in-process
//! runner ([`sim`]) that plays a scenario tick by tick with the pure agent and plant
//! logic, and the [`report`] that turns what happened (per-tick observations,
//! agent events, messages) into the paper's claims: funnel ratios, steady-state
//! error against the bound, events per edge, Zeno check, supply–demand balance
//! and simultaneous depletion. The `bess-hil` binary (src/main.rs) is the CLI.
//!
//! Message ordering rule shared by every runner: a message sent at tick k is
//! applied by its receiver at tick k + 1, so results never depend on scheduling.

pub mod driver;
pub mod files;
pub mod offline;
pub mod replay;
pub mod report;
pub mod schedulability;
pub mod sim;
pub mod timing;
pub mod trace;

pub use report::{Metrics, Report};
pub use sim::{messages_csv, simulate, simulate_logged, Sim};
pub mod ipc;
pub mod runtime;
