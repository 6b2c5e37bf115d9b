//! bess-hil agent: the pure logic of one battery agent.
//!
//! Each agent runs two distributed dynamic-average-tracking estimators with
//! prescribed performance (eq. 9a–9d): P̂_a,i tracks the average load D_a and
//! Ê_a,i the average SoC E_a. Neighbours exchange estimates only when a trigger
//! fires (event trigger eq. 10, self trigger eq. 19, or a time-triggered baseline);
//! the agent allocates its power by eq. (Pcal).
//!
//! Data flow of one tick ([`Agent::step`]): link changes → for each estimator:
//! x̂ = z + x, handle received [`EdgeMessage`]s (exchange protocol: requests are
//! answered, agreed pairs are switched to at their apply tick, triggers evaluated;
//! certified protocol: the tick's updates applied and the certificate computed) →
//! allocate P_i from the estimates → integrate z over the tick (RK4; the exchange
//! protocol's funnel guard) → certified protocol: propagate the edge models and
//! send the updates the own-error rule asks for. No I/O, no clocks, no allocation
//! after warm-up: the process shell wires it to shared memory, and the
//! deterministic runner calls it directly.
//!
//! Modules, bottom-up: [`funnel`] (ρ, T, J_T, h — eq. 5–7), [`trigger`] (eq. 10,
//! 19), [`certified`] (the certified edge models, the default of event mode),
//! [`edge`] (the protocols per neighbour), [`estimator`] (eq. 9 and the guard),
//! [`allocation`] (Pcal), [`agent`] (the step), [`driver`] (what every runner does
//! around the step: link changes from the plant's mask, lossy-link delays), and
//! [`edge_funnels`] (each edge's funnel as its ends report it: how the report
//! and the live observer judge eq. 8 from outside the agents). The
//! `bess-agent` process is the package in `process/`.

#![forbid(unsafe_code)]

pub mod agent;
pub mod allocation;
pub mod certified;
pub mod config;
pub mod driver;
pub mod edge;
pub mod edge_funnels;
pub mod estimator;
pub mod funnel;
pub mod message;
pub mod transport;
pub mod trigger;

pub use agent::{Agent, Measurement, Setpoint, StepInput, StepOutput};
pub use config::{AgentConfig, AgentConfigError};
pub use driver::StepDriver;
pub use edge_funnels::EdgeFunnels;
pub use message::{AgentEvent, Cause, EdgeMessage, Estimator, GuardAction, LinkChange, Payload};
pub use transport::{Transport, Verdict};
