//! bess-bus: what every process of a run links — the channels, their message
//! layouts, the iceoryx2 namespace they live in, and the process facts (exit
//! codes, modes, clocks, real-time controls, every libc call).
//!
//! Data flow of one tick over the bus (service names from [`Channel::topic`], all
//! under the run's iceoryx2 prefix `bess_<run id>_`, so two runs never meet):
//!
//! | channel | message | publishers → subscribers | file |
//! |---|---|---|---|
//! | `bess/measurement/{id}` | [`MeasurementMsg`] | plant → agent `id` (+ observers) | [`plant_to_agent`] |
//! | `bess/wake/{id}` | event | plant → agent `id`: a measurement is waiting | [`Wake`] |
//! | `bess/edge/{id}` | [`EdgeMsg`] | agent `id` → its neighbours (+ observers), on triggers | [`agent_to_agent`] |
//! | `bess/setpoint` | [`SetpointMsg`] | every agent → plant (+ observers) | [`agent_to_plant`] |
//! | `bess/wake/plant` | event | agents → plant: a setpoint is waiting | [`Wake`] |
//! | `bess/agent_event` | [`AgentEventMsg`] | every agent → observers | [`agent_to_observers`] |
//! | `bess/telemetry` | [`TelemetryMsg`] | every agent → observers | [`agent_to_observers`] |
//! | `bess/plant_tick` | [`PlantTickMsg`] | plant → observers | [`plant_to_observers`] |
//! | `bess/supervision` | [`SupervisionMsg`] | launchers → plant: crashes, respawns; plant → the agent's launcher: start or kill it; plant → observers: departures, rejoins | [`supervision`] |
//! | `bess/recorder_status` | [`RecorderStatusMsg`] | recorder → observers, every 100 ms | [`recorder_to_observers`] |
//! | `bess/recorder_progress` | [`RecorderProgressMsg`] | recorder → plant (lockstep back-pressure; not logged) | [`recorder_to_observers`] |
//! | `bess/live_stats` | JSON | the live observer → its WebSocket clients only (no iceoryx2 service; not logged) | `bess-live` |
//!
//! Every layout is `#[repr(C)]`, fixed-size, starts with a [`Header`] and carries a
//! stable iceoryx2 type name (`bess_hil::…`: old logs and other-language agents
//! depend on it). Kind bytes are `#[repr(u8)]` enums whose `TryFrom<u8>` rejects
//! unknown codes ([`CodeError`]).

/// `TryFrom<u8>` for a `#[repr(u8)]` kind enum: the listed variants by their code,
/// any other code a [`CodeError`] (never a default).
macro_rules! kind_codes {
    ($t:ident: $($v:ident),+ $(,)?) => {
        impl TryFrom<u8> for $t {
            type Error = $crate::CodeError;
            fn try_from(code: u8) -> Result<Self, $crate::CodeError> {
                [$($t::$v),+]
                    .into_iter()
                    .find(|k| *k as u8 == code)
                    .ok_or($crate::CodeError::new(stringify!($t), code))
            }
        }
    };
}
pub(crate) use kind_codes;

pub mod agent_to_agent;
pub mod agent_to_observers;
pub mod agent_to_plant;
pub mod channel;
pub mod fields;
pub mod header;
pub mod namespace;
pub mod plant_to_agent;
pub mod plant_to_observers;
pub mod recorder_to_observers;
pub mod schema;
pub mod supervision;

pub use agent_to_agent::{EdgeKind, EdgeMsg};
pub use agent_to_observers::{
    AgentEventKind, AgentEventMsg, AppliedRef, TelemetryMsg, APPLIED_PER_SAMPLE,
};
pub use agent_to_plant::{setpoint_columns, SetpointColumns, SetpointMsg};
pub use channel::{edge_readers, rows, Channel, Live, Message, Role, Row, Topology, Visit, Wake};
pub use header::{
    host_launcher_id, is_launcher, is_supervisor, HasHeader, Header, SequenceGaps, BRIDGE_ID,
    LAUNCHER_ID, MAX_HOSTS, PLANT_ID, RECORDER_ID,
};
pub use namespace::{
    owner_file, read_scenario_card, remove_namespace_files, sanitize_run_id, scenario_card, send,
    stall_buffer, write_scenario_card, Ipc, IpcThreadsafe, Namespace,
};
pub use plant_to_agent::MeasurementMsg;
pub use plant_to_observers::{InForce, PlantTickMsg, AGE_SATURATED, NO_SETPOINT};
pub use recorder_to_observers::{RecorderProgressMsg, RecorderStatusMsg};
pub use supervision::{SupervisionKind, SupervisionMsg, HOST_LOST};

/// A kind byte that names no known kind: a corrupt sample, or a peer built from a
/// different layout. Never mapped to a default.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("unknown {what} code {code}")]
pub struct CodeError {
    pub what: &'static str,
    pub code: u8,
}

impl CodeError {
    pub fn new(what: &'static str, code: u8) -> CodeError {
        CodeError { what, code }
    }
}
