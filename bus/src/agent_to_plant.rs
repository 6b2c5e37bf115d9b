//! Agent → plant: the setpoint of one tick (and the ready announcement).

use crate::header::{has_header, HasHeader, Header};
use iceoryx2::prelude::*;

crate::message! { "bess_hil::Setpoint", "bess_hil/msg/Setpoint",
    /// Agent → plant, every tick (and once with `ready = 1` before tick 0).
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
        /// `bess_run::process::controls`).
        pub controls_requested: u8,
        pub controls_granted: u8,
        #[serde(skip)]
        pub _reserved: [u8; 5],
    }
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

has_header!(SetpointMsg);
