//! Shared-memory payloads: the one home of every message layout. All are `#[repr(C)]`,
//! fixed-size, and carry a stable iceoryx2 type name (iceoryx2 matches types by
//! name, size and alignment). Every sample starts with a [`Header`].

use bess_agent::{EdgeMessage, Estimator, Payload};
use iceoryx2::prelude::*;

/// Sender, sequence number, the tick and sim time it belongs to, and a
/// CLOCK_MONOTONIC send stamp (iceoryx2 headers carry no time).
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, serde::Serialize, serde::Deserialize,
)]
#[repr(C)]
#[type_name("bess_hil::Header")]
pub struct Header {
    /// Battery id, or [`PLANT_ID`] for the plant.
    pub sender: u32,
    #[serde(skip)]
    pub _reserved: u32,
    pub seq: u64,
    pub tick: u64,
    /// Simulated time of `tick` (hours).
    pub sim_time: f64,
    /// CLOCK_MONOTONIC at send, ns.
    pub send_stamp_ns: u64,
}

/// Sender id of the plant.
pub const PLANT_ID: u32 = 0;

/// Plant → one agent, every tick: its measurement and the state of its links.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, serde::Serialize, serde::Deserialize,
)]
#[repr(C)]
#[type_name("bess_hil::Measurement")]
pub struct MeasurementMsg {
    pub header: Header,
    pub soc: f64,
    pub load: f64,
    /// D_a, only for the node baseline's leader (else 0).
    pub average_load: f64,
    /// Bit `p − 1` set ⇔ the link to neighbour `p` carries traffic this tick.
    pub links_up: u64,
    pub connected: u8,
    /// 1: the run is over; the agent answers nothing and exits.
    pub stop: u8,
    #[serde(skip)]
    pub _reserved: [u8; 6],
}

/// Agent → plant, every tick (and once with `ready = 1` before tick 0).
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, serde::Serialize, serde::Deserialize,
)]
#[repr(C)]
#[type_name("bess_hil::Setpoint")]
pub struct SetpointMsg {
    pub header: Header,
    /// P_i.
    pub power: f64,
    /// P̂_a,i(t_k).
    pub power_estimate: f64,
    /// Ê_a,i(t_k).
    pub soc_estimate: f64,
    /// max |dh̃/dt| this tick, per estimator.
    pub h_tilde_rate: [f64; 2],
    /// Edge messages this agent applied this tick.
    pub messages_applied: u32,
    /// The agent's process id (in the ready announcement), so the plant can
    /// execute `kill` events on the real process.
    pub pid: u32,
    pub ready: u8,
    /// Ready announcement: real-time controls asked for / in force (bit sets of
    /// `runtime::controls`).
    pub controls_requested: u8,
    pub controls_granted: u8,
    #[serde(skip)]
    pub _reserved: [u8; 5],
}

/// The columns the plant and the metrics need from the setpoints in force at a
/// tick (`None`: no live agent): powers, `[P̂, Ê]` estimates, `[power, soc]` |dh̃/dt|.
pub type SetpointColumns = (Vec<Option<f64>>, Vec<Option<[f64; 2]>>, Vec<[f64; 2]>);

pub fn setpoint_columns(in_force: &[Option<SetpointMsg>]) -> SetpointColumns {
    (
        in_force.iter().map(|s| s.map(|s| s.power)).collect(),
        in_force
            .iter()
            .map(|s| s.map(|s| [s.power_estimate, s.soc_estimate]))
            .collect(),
        in_force
            .iter()
            .map(|s| s.map_or([0.0; 2], |s| s.h_tilde_rate))
            .collect(),
    )
}

/// One edge message an agent applied at a tick, identified as logged on the wire.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, serde::Serialize, serde::Deserialize,
)]
#[repr(C)]
#[type_name("bess_hil::AppliedRef")]
pub struct AppliedRef {
    pub from: u32,
    pub exchange: u32,
    /// The tick it went on the wire (its header tick).
    pub wire_tick: u64,
    pub estimator: u8,
    pub kind: u8,
    #[serde(skip)]
    pub _reserved: [u8; 6],
}

/// Applied-message refs per telemetry sample; more go into further samples.
pub const APPLIED_PER_SAMPLE: usize = 16;

/// Agent → observers, every tick: per-step telemetry and the edge messages the step
/// applied (so a replay can feed each step exactly its inputs).
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, serde::Serialize, serde::Deserialize,
)]
#[repr(C)]
#[type_name("bess_hil::Telemetry")]
pub struct TelemetryMsg {
    pub header: Header,
    /// Largest local |x̂_i − x̂_j(held)|/ρ per estimator.
    pub local_funnel_ratio: [f64; 2],
    /// Wall time of the step, ns (0 in continuation samples).
    pub compute_ns: u64,
    /// Index of this sample among the tick's telemetry samples.
    pub part: u32,
    pub applied_count: u32,
    pub applied: [AppliedRef; APPLIED_PER_SAMPLE],
}

/// Agent → neighbours: one edge message, only when a trigger fires.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, serde::Serialize, serde::Deserialize,
)]
#[repr(C)]
#[type_name("bess_hil::EdgeSample")]
pub struct EdgeMsg {
    pub header: Header,
    pub to: u32,
    /// 0 power, 1 SoC.
    pub estimator: u8,
    /// 0 request, 1 reply, 2 sample.
    pub kind: u8,
    #[serde(skip)]
    pub _reserved: [u8; 2],
    pub exchange: u32,
    #[serde(skip)]
    pub _reserved2: u32,
    pub sent_tick: u64,
    pub apply_tick: u64,
    pub value: f64,
    pub rate: f64,
    /// Reply only: the replier's funnel before the pair (ρ0 NaN: none).
    pub funnel_rho0: f64,
    pub funnel_start: f64,
}

/// Agent → observers: one [`bess_agent::AgentEvent`] (funnel starts, drops,
/// violations, guard actions).
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, serde::Serialize, serde::Deserialize,
)]
#[repr(C)]
#[type_name("bess_hil::AgentEvent")]
pub struct AgentEventMsg {
    pub header: Header,
    pub peer: u32,
    /// 0 funnel started, 1 edge dropped, 2 violation, 3 forced trigger, 4 margin
    /// exchange, 5 retry.
    pub kind: u8,
    pub estimator: u8,
    pub restart: u8,
    #[serde(skip)]
    pub _reserved: u8,
    /// ρ0 (funnel started) or ξ (violation).
    pub a: f64,
    /// Funnel start time.
    pub b: f64,
}

/// What a [`SupervisionMsg`] says happened.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum SupervisionKind {
    /// Launcher: the agent process exited without being told to.
    Crashed = 0,
    /// Launcher: it started a new agent process for the battery.
    Respawned = 1,
    /// Launcher: the battery stays without an agent (policy or restart limit).
    GivenUp = 2,
    /// Plant: from this tick the battery is out (bus and links down, as `isolate`).
    Departed = 3,
    /// Plant: from this tick the battery's new agent is in (funnel-restart rejoin).
    Rejoined = 4,
}

impl TryFrom<u8> for SupervisionKind {
    type Error = u8;
    fn try_from(code: u8) -> Result<Self, u8> {
        use SupervisionKind::*;
        [Crashed, Respawned, GivenUp, Departed, Rejoined]
            .into_iter()
            .find(|k| *k as u8 == code)
            .ok_or(code)
    }
}

/// Launcher → plant (+ observers): an agent process crashed, was respawned, or is
/// given up; plant → observers: the tick at which it took the battery out or back
/// in (a replay applies exactly these). Header sender: [`LAUNCHER_ID`] or
/// [`PLANT_ID`]; the header's tick is the plant's tick (0 from the launcher).
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, serde::Serialize, serde::Deserialize,
)]
#[repr(C)]
#[type_name("bess_hil::Supervision")]
pub struct SupervisionMsg {
    pub header: Header,
    pub battery: u32,
    /// The agent process it is about.
    pub pid: u32,
    /// A [`SupervisionKind`].
    pub kind: u8,
    #[serde(skip)]
    pub _reserved: [u8; 3],
    /// How the process ended: its exit code (`signal == 0`) or the signal.
    pub exit_code: u32,
    pub signal: u32,
    #[serde(skip)]
    pub _reserved2: u32,
}

impl SupervisionMsg {
    /// "signal 9" or "exit code 3".
    pub fn how(&self) -> String {
        if self.signal != 0 {
            format!("signal {}", self.signal)
        } else {
            format!("exit code {}", self.exit_code)
        }
    }
}

/// Sender id of the launcher's samples.
pub const LAUNCHER_ID: u32 = u32::MAX - 1;

/// `PlantTickMsg::in_force_age` value: no setpoint in force (agent dead or not up).
pub const NO_SETPOINT: u8 = u8::MAX;

/// Plant → observers, every tick: the tick's timing and which setpoint each agent
/// had in force when the plant integrated eq. (1), so a replay of a realtime run
/// applies exactly what the plant applied.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, serde::Serialize, serde::Deserialize,
)]
#[repr(C)]
#[type_name("bess_hil::PlantTick")]
pub struct PlantTickMsg {
    pub header: Header,
    /// The tick's absolute deadline (CLOCK_MONOTONIC ns; 0 in lockstep).
    pub deadline_ns: u64,
    /// Wake-up minus deadline, ns (0 in lockstep).
    pub lateness_ns: u64,
    /// Plant work of the tick (wake-up to sleep), ns.
    pub compute_ns: u64,
    /// Time left before the deadline when the plant went to sleep, ns.
    pub idle_ns: u64,
    /// Whole periods the wake-up was late by (> 0: an overrun).
    pub overrun_periods: u64,
    /// Largest measurement send → setpoint received by the plant, over the agents
    /// that answered this tick, ns (lockstep only; 0 in realtime).
    pub chain_max_ns: u64,
    /// Live agents whose setpoint for this tick was not there at the deadline.
    pub late_setpoints: u32,
    /// Agents with a setpoint of this very tick.
    pub fresh_setpoints: u32,
    /// Per battery index (0–31, 32–63): ticks since the setpoint in force was
    /// computed, saturating at 254; [`NO_SETPOINT`] if none was in force.
    pub in_force_age: [u8; 32],
    pub in_force_age_hi: [u8; 32],
}

impl PlantTickMsg {
    /// The age of battery `i`'s setpoint in force.
    pub fn age_of(&self, i: usize) -> u8 {
        if i < 32 {
            self.in_force_age[i]
        } else {
            self.in_force_age_hi
                .get(i - 32)
                .copied()
                .unwrap_or(NO_SETPOINT)
        }
    }
    pub fn set_age(&mut self, i: usize, age: u8) {
        if i < 32 {
            self.in_force_age[i] = age;
        } else if let Some(a) = self.in_force_age_hi.get_mut(i - 32) {
            *a = age;
        }
    }
}

/// Recorder → plant, after each drain pass that took a new plant tick: the header's
/// tick is the last plant tick written to the log. A lockstep plant waits on it so
/// that a stalled recorder slows the run instead of losing samples. Not recorded.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, serde::Serialize, serde::Deserialize,
)]
#[repr(C)]
#[type_name("bess_hil::RecorderProgress")]
pub struct RecorderProgressMsg {
    pub header: Header,
}

/// Recorder → observers, every 100 ms: how far behind the recorder runs.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, serde::Serialize, serde::Deserialize,
)]
#[repr(C)]
#[type_name("bess_hil::RecorderStatus")]
pub struct RecorderStatusMsg {
    pub header: Header,
    /// Largest receive time − send stamp over the interval, ns.
    pub lag_max_ns: u64,
    /// Mean of the same, ns.
    pub lag_mean_ns: u64,
    /// Most samples taken in one drain pass over the interval (what had queued up).
    pub backlog_max: u64,
    /// Messages written so far.
    pub written: u64,
    /// Sequence gaps (lost samples) so far, all channels.
    pub lost: u64,
    /// Bytes of the current segment file at the last flush.
    pub file_bytes: u64,
    pub segment: u32,
    #[serde(skip)]
    pub _reserved: u32,
}

fn estimator_code(e: Estimator) -> u8 {
    e as u8
}

fn estimator_of(code: u8) -> Estimator {
    if code == 0 {
        Estimator::Power
    } else {
        Estimator::Soc
    }
}

impl EdgeMsg {
    pub fn from_message(m: &EdgeMessage, header: Header) -> EdgeMsg {
        let (kind, value, rate, apply_tick) = match m.payload {
            Payload::Request { value, rate } => (0, value, rate, 0),
            Payload::Reply {
                value,
                rate,
                apply_tick,
                ..
            } => (1, value, rate, apply_tick),
            Payload::Sample { value } => (2, value, 0.0, 0),
        };
        EdgeMsg {
            header,
            to: m.to,
            estimator: estimator_code(m.estimator),
            kind,
            exchange: m.seq,
            sent_tick: m.sent_tick,
            apply_tick,
            value,
            rate,
            funnel_rho0: match m.payload {
                Payload::Reply { funnel_rho0, .. } => funnel_rho0,
                _ => f64::NAN,
            },
            funnel_start: match m.payload {
                Payload::Reply { funnel_start, .. } => funnel_start,
                _ => 0.0,
            },
            ..Default::default()
        }
    }

    pub fn to_message(&self) -> EdgeMessage {
        let payload = match self.kind {
            0 => Payload::Request {
                value: self.value,
                rate: self.rate,
            },
            1 => Payload::Reply {
                value: self.value,
                rate: self.rate,
                apply_tick: self.apply_tick,
                funnel_rho0: self.funnel_rho0,
                funnel_start: self.funnel_start,
            },
            _ => Payload::Sample { value: self.value },
        };
        EdgeMessage {
            from: self.header.sender,
            to: self.to,
            estimator: estimator_of(self.estimator),
            seq: self.exchange,
            sent_tick: self.sent_tick,
            payload,
        }
    }
}

impl AgentEventMsg {
    pub fn from_event(e: &bess_agent::AgentEvent, header: Header) -> AgentEventMsg {
        use bess_agent::{AgentEvent::*, GuardAction};
        let base = AgentEventMsg {
            header,
            ..Default::default()
        };
        match *e {
            FunnelStarted {
                peer,
                estimator,
                rho0,
                start,
                restart,
            } => AgentEventMsg {
                peer,
                kind: 0,
                estimator: estimator_code(estimator),
                restart: restart as u8,
                a: rho0,
                b: start,
                ..base
            },
            EdgeDropped { peer, estimator } => AgentEventMsg {
                peer,
                kind: 1,
                estimator: estimator_code(estimator),
                ..base
            },
            FunnelViolation {
                peer,
                estimator,
                xi,
            } => AgentEventMsg {
                peer,
                kind: 2,
                estimator: estimator_code(estimator),
                a: xi,
                ..base
            },
            Guard {
                peer,
                estimator,
                action,
            } => AgentEventMsg {
                peer,
                kind: match action {
                    GuardAction::ForcedTrigger => 3,
                    GuardAction::MarginExchange => 4,
                    GuardAction::Retry => 5,
                },
                estimator: estimator_code(estimator),
                ..base
            },
            LinkFault {
                peer,
                estimator,
                copies,
                delay_ticks,
            } => AgentEventMsg {
                peer,
                kind: 6,
                estimator: estimator_code(estimator),
                restart: copies,
                a: delay_ticks as f64,
                ..base
            },
        }
    }

    pub fn to_event(&self) -> bess_agent::AgentEvent {
        use bess_agent::{AgentEvent::*, GuardAction};
        let (peer, estimator) = (self.peer, estimator_of(self.estimator));
        match self.kind {
            0 => FunnelStarted {
                peer,
                estimator,
                rho0: self.a,
                start: self.b,
                restart: self.restart != 0,
            },
            1 => EdgeDropped { peer, estimator },
            2 => FunnelViolation {
                peer,
                estimator,
                xi: self.a,
            },
            3 => Guard {
                peer,
                estimator,
                action: GuardAction::ForcedTrigger,
            },
            4 => Guard {
                peer,
                estimator,
                action: GuardAction::MarginExchange,
            },
            6 => LinkFault {
                peer,
                estimator,
                copies: self.restart,
                delay_ticks: self.a as u64,
            },
            _ => Guard {
                peer,
                estimator,
                action: GuardAction::Retry,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use bess_agent::AgentEvent;

    #[test]
    fn edge_messages_round_trip() {
        let cases = [
            Payload::Request {
                value: 0.25,
                rate: -1.5,
            },
            Payload::Reply {
                value: 0.125,
                rate: 2.0,
                apply_tick: 9,
                funnel_rho0: 0.6,
                funnel_start: 3.0,
            },
            Payload::Sample { value: -3.0 },
        ];
        for payload in cases {
            let m = EdgeMessage {
                from: 3,
                to: 4,
                estimator: Estimator::Soc,
                seq: 7,
                sent_tick: 8,
                payload,
            };
            let h = Header {
                sender: 3,
                ..Default::default()
            };
            assert_eq!(EdgeMsg::from_message(&m, h).to_message(), m);
        }
    }

    #[test]
    fn agent_events_round_trip() {
        let events = [
            AgentEvent::FunnelStarted {
                peer: 2,
                estimator: Estimator::Power,
                rho0: 0.6,
                start: 3.0,
                restart: true,
            },
            AgentEvent::EdgeDropped {
                peer: 5,
                estimator: Estimator::Soc,
            },
            AgentEvent::FunnelViolation {
                peer: 1,
                estimator: Estimator::Soc,
                xi: 1.2,
            },
            AgentEvent::Guard {
                peer: 1,
                estimator: Estimator::Power,
                action: bess_agent::GuardAction::MarginExchange,
            },
        ];
        for e in events {
            assert_eq!(
                AgentEventMsg::from_event(&e, Header::default()).to_event(),
                e
            );
        }
    }
}
