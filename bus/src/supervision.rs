//! Launcher ⇄ plant: crashes, respawns and give-ups of agent processes (launcher
//! → plant), the plant's requests to start or kill one (plant → the launcher of
//! the agent's host), and the ticks at which the plant took a battery out or back
//! in (plant → observers).

use crate::header::{has_header, HasHeader, Header};
use iceoryx2::prelude::*;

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
    /// Plant → launcher: a scenario `restart` of the battery at this tick; the
    /// launcher, the one builder of agent command lines, starts the process.
    RestartRequested = 5,
    /// Plant → the agent's host: a scenario `kill` (or a silent agent) of a
    /// battery whose process runs on another host, where the plant cannot signal
    /// it; that host's launcher SIGKILLs it.
    KillRequested = 6,
}

crate::kind_codes!(
    SupervisionKind: Crashed,
    Respawned,
    GivenUp,
    Departed,
    Rejoined,
    RestartRequested,
    KillRequested,
);

crate::message! { "bess_hil::Supervision", "bess_hil/msg/Supervision",
    /// Launcher → plant (+ observers): an agent process crashed, was respawned, or is
    /// given up; plant → observers: the tick at which it took the battery out or back
    /// in (a replay applies exactly these), and its requests to start or kill an
    /// agent (to the launcher of the agent's host). Header sender: a launcher
    /// ([`LAUNCHER_ID`], or another host's [`crate::host_launcher_id`]), a bridge
    /// ([`crate::BRIDGE_ID`]: a host was lost) or [`PLANT_ID`]; the header's tick is
    /// the plant's tick (0 from a launcher or a bridge).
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
}

/// [`SupervisionMsg::exit_code`] of a crash a bridge reports: the agent's host
/// went away (its bridge's zenoh session ended), how the process ended is unknown.
pub const HOST_LOST: u32 = u32::MAX;

impl SupervisionMsg {
    /// "signal 9", "exit code 3", or that its host was lost.
    pub fn how(&self) -> String {
        if self.signal == 0 && self.exit_code == HOST_LOST {
            "its host was lost (the bridge's session ended)".into()
        } else if self.signal != 0 {
            format!("signal {}", self.signal)
        } else {
            format!("exit code {}", self.exit_code)
        }
    }
}

has_header!(SupervisionMsg);
