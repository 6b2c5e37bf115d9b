//! `bess-bridge`: one per host of a run that spans hosts. It carries exactly the
//! samples [`bess_bridge::routes`] names between this host's iceoryx2 services
//! and the other hosts' bridges, over zenoh (peer mode, TCP to the endpoints of
//! the hosts file only, scouting off).
//!
//! The hosts form a star around the plant's host: every other host talks only to
//! it, and it relays what one agent host sends another. Each pair of hosts has one
//! zenoh stream per direction ([`bess_bridge::link_key`]), so samples arrive in
//! the order they were sent. Two sides:
//!
//! - **out** (a thread of ours): waits for the local wake-ups that mean "a sample
//!   for another host is there" (the plant's wakes of remote agents, the agents'
//!   wakes of a remote plant), at most a millisecond, and drains the local
//!   services. The samples that wake a reader on the far side (measurements,
//!   setpoints) are taken first and sent last, so every edge message an agent
//!   sent before its setpoint — and so before the plant's next measurement — is
//!   on the wire before it: in lockstep the far side steps with the same inputs
//!   as on one host.
//! - **in** (zenoh's receiving thread, a callback, with thread-safe iceoryx2
//!   ports): takes the streams to this host in order, relays (on the plant's
//!   host) what another host reads, publishes what this host reads into its
//!   iceoryx2 service with the runtime's own QoS, and then notifies the reader.
//!   No hand-off to another thread: that is a wake-up less per direction.
//!
//! Samples cross as their CDR encoding with the header unchanged (sender,
//! sequence number, tick, stamps), so the recorder's loss accounting sees a gap
//! on any host. A setpoint keeps its agent's pid: the plant tells a restarted
//! process from the one before by it, and never signals a remote one (it is told
//! which agents are remote, and asks their host's launcher over
//! `bess/supervision` instead). The bridge exits half a second
//! after the run's stop went through it, on SIGINT/SIGTERM, or after
//! `idle_exit_s` without a sample.
//!
//! The parts: `plan` (what this host carries, from the routes), `out_side` and
//! `in_side` (one port per channel of the table that crosses here, opened by a
//! table visitor for the channel's payload type, so a row added to the table needs
//! no code here), and `session` (zenoh, the hosts' presence, the run's loop and
//! its end).

use anyhow::Result;
use bess_config::{Placement, ValidScenario};
use bess_run::exit;

mod in_side;
mod out_side;
mod plan;
mod session;

pub use session::run;

pub struct BridgeOptions<'a> {
    pub scenario: &'a ValidScenario,
    pub placement: &'a Placement,
    /// This host (index into the placement).
    pub host: usize,
    pub run_id: &'a str,
    /// Exit this many seconds after the last sample (a run that ended unseen).
    pub idle_exit_s: f64,
}

/// Which host of `p` is `name`, or why not.
pub fn host_index(p: &Placement, name: &str) -> Result<usize> {
    p.index_of(name).ok_or_else(|| {
        let names: Vec<&str> = p.hosts.iter().map(|h| h.name.as_str()).collect();
        bess_run::fail(
            exit::ERROR,
            format!("no host {name:?} in the hosts file (its hosts: {names:?})"),
        )
    })
}

/// The benchmark ping-pongs' closing line: how many round trips, their mean and
/// percentiles (µs), as JSON. `rtt_us` is sorted in place; at least one.
pub fn round_trips_json(rtt_us: &mut [f64]) -> String {
    rtt_us.sort_by(f64::total_cmp);
    let at = |q: f64| rtt_us[((rtt_us.len() - 1) as f64 * q) as usize];
    let mean = rtt_us.iter().sum::<f64>() / rtt_us.len().max(1) as f64;
    format!(
        "{{\"rounds\": {}, \"mean_us\": {mean:.1}, \"p50_us\": {:.1}, \"p99_us\": {:.1}, \"max_us\": {:.1}}}",
        rtt_us.len(),
        at(0.5),
        at(0.99),
        at(1.0)
    )
}
