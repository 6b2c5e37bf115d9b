//! Every channel of a run, named once. The services (and the MCAP topics, which are
//! the same strings) are derived from [`Channel::topic`]; every reader of a log or
//! a service parses a topic back through [`Channel::parse`] instead of spelling
//! `"bess/…"` itself. Wake-ups are iceoryx2 events, not channels: [`Wake`].

use bess_config::ValidScenario;

/// Every topic begins with this.
pub const PREFIX: &str = "bess/";

/// One publish-subscribe channel of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Channel {
    /// Plant → agent `id`: its measurement ([`crate::MeasurementMsg`]), every tick.
    Measurement(u32),
    /// Every agent → plant: its setpoint ([`crate::SetpointMsg`]), every tick.
    Setpoint,
    /// Agent `id` → its neighbours: edge messages ([`crate::EdgeMsg`]), on triggers.
    Edge(u32),
    /// Every agent → observers: [`crate::AgentEventMsg`].
    AgentEvent,
    /// Every agent → observers: per-step [`crate::TelemetryMsg`].
    Telemetry,
    /// Plant → observers: [`crate::PlantTickMsg`], every tick.
    PlantTick,
    /// Launcher ⇄ plant (+ observers): [`crate::SupervisionMsg`].
    Supervision,
    /// Recorder → observers: [`crate::RecorderStatusMsg`], every 100 ms.
    RecorderStatus,
    /// Recorder → plant: [`crate::RecorderProgressMsg`] (lockstep back-pressure; not logged).
    RecorderProgress,
    /// The live observer's own account (JSON, only on its WebSocket; no iceoryx2
    /// service, not logged): what it received, forwarded, downsampled and lost.
    LiveStats,
    /// The live observer's per-edge funnel ratios, twenty times a second (JSON,
    /// only on its WebSocket, like [`Channel::LiveStats`]).
    LiveFunnels,
}

/// The fixed-name channels, in the order the recorder drains them.
const FIXED: [(Channel, &str); 9] = [
    (Channel::Setpoint, "setpoint"),
    (Channel::AgentEvent, "agent_event"),
    (Channel::Telemetry, "telemetry"),
    (Channel::PlantTick, "plant_tick"),
    (Channel::Supervision, "supervision"),
    (Channel::RecorderStatus, "recorder_status"),
    (Channel::RecorderProgress, "recorder_progress"),
    (Channel::LiveStats, "live_stats"),
    (Channel::LiveFunnels, "live_funnels"),
];
const MEASUREMENT: &str = "measurement/";
const EDGE: &str = "edge/";

impl Channel {
    /// The service name and MCAP topic, e.g. `bess/measurement/3`.
    pub fn topic(&self) -> String {
        match self {
            Channel::Measurement(id) => format!("{PREFIX}{MEASUREMENT}{id}"),
            Channel::Edge(id) => format!("{PREFIX}{EDGE}{id}"),
            fixed => {
                let name = FIXED
                    .iter()
                    .find(|(c, _)| c == fixed)
                    .map_or("", |(_, n)| n);
                format!("{PREFIX}{name}")
            }
        }
    }

    /// The channel of a topic; `None` for anything that is not one of ours.
    pub fn parse(topic: &str) -> Option<Channel> {
        let rest = topic.strip_prefix(PREFIX)?;
        let id = |s: &str| s.parse::<u32>().ok().filter(|_| !s.starts_with('+'));
        if let Some(n) = rest.strip_prefix(MEASUREMENT) {
            return id(n).map(Channel::Measurement);
        }
        if let Some(n) = rest.strip_prefix(EDGE) {
            return id(n).map(Channel::Edge);
        }
        FIXED.iter().find(|(_, n)| *n == rest).map(|(c, _)| *c)
    }

    /// Whether the recorder logs it (the progress channel only paces the plant; the
    /// live observer's own channels exist only on its WebSocket).
    pub fn is_logged(&self) -> bool {
        !matches!(
            self,
            Channel::RecorderProgress | Channel::LiveStats | Channel::LiveFunnels
        )
    }

    /// The topic of a family for per-family accounting (`bess/edge` for every
    /// `bess/edge/{id}`).
    pub fn family(&self) -> String {
        match self {
            Channel::Measurement(_) => format!("{PREFIX}{}", MEASUREMENT.trim_end_matches('/')),
            Channel::Edge(_) => format!("{PREFIX}{}", EDGE.trim_end_matches('/')),
            c => c.topic(),
        }
    }

    /// Every channel a run of `v` logs, in the recorder's drain order: measurements,
    /// setpoints, edges, then the observers' channels.
    pub fn logged(v: &ValidScenario) -> Vec<Channel> {
        v.ids
            .iter()
            .map(|&id| Channel::Measurement(id))
            .chain([Channel::Setpoint])
            .chain(v.ids.iter().map(|&id| Channel::Edge(id)))
            .chain([
                Channel::AgentEvent,
                Channel::Telemetry,
                Channel::PlantTick,
                Channel::Supervision,
                Channel::RecorderStatus,
            ])
            .collect()
    }
}

impl std::fmt::Display for Channel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.topic())
    }
}

/// How many subscribers agent `id`'s edge service admits besides the observers: one
/// per neighbour. The one place this is computed (every process must open the
/// service with the same QoS).
pub fn edge_readers(v: &ValidScenario, id: u32) -> usize {
    v.index_of(id).map_or(0, |i| v.graph.neighbours(i).len())
}

/// An iceoryx2 event that wakes a process: a measurement waits for agent `id`, or
/// a setpoint waits for the plant.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wake {
    Agent(u32),
    Plant,
}

impl Wake {
    pub fn topic(&self) -> String {
        match self {
            Wake::Agent(id) => format!("{PREFIX}wake/{id}"),
            Wake::Plant => format!("{PREFIX}wake/plant"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_channel_parses_back_from_its_topic() {
        let all = [
            Channel::Measurement(1),
            Channel::Measurement(64),
            Channel::Setpoint,
            Channel::Edge(7),
            Channel::AgentEvent,
            Channel::Telemetry,
            Channel::PlantTick,
            Channel::Supervision,
            Channel::RecorderStatus,
            Channel::RecorderProgress,
            Channel::LiveStats,
            Channel::LiveFunnels,
        ];
        for c in all {
            assert_eq!(Channel::parse(&c.topic()), Some(c), "{c}");
        }
        assert_eq!(Channel::Measurement(3).topic(), "bess/measurement/3");
        assert_eq!(Channel::PlantTick.topic(), "bess/plant_tick");
        assert_eq!(Channel::Edge(2).family(), "bess/edge");
    }

    #[test]
    fn topics_that_are_not_ours_do_not_parse() {
        for t in [
            "bess/measurement/",
            "bess/measurement/x",
            "bess/measurement/+1",
            "bess/edge/-1",
            "bess/setpoints",
            "other/setpoint",
            "bess/wake/plant",
            "",
        ] {
            assert_eq!(Channel::parse(t), None, "{t}");
        }
    }
}
