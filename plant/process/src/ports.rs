//! The plant's iceoryx2 ports: one measurement publisher and wake-up notifier per
//! agent, the setpoint subscriber, the per-tick timing publisher, supervision in
//! and out, and the recorder's progress.

use anyhow::Result;
use bess_bus::{
    Ipc, MeasurementMsg, Namespace, PlantTickMsg, RecorderProgressMsg, SetpointMsg, SupervisionMsg,
};
use bess_config::ValidScenario;
use iceoryx2::node::Node;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use std::time::Duration;

/// The plant's iceoryx2 ports.
pub(super) struct Ports {
    pub node: Node<Ipc>,
    pub measurements: Vec<Publisher<Ipc, MeasurementMsg, ()>>,
    pub wakes: Vec<Notifier<Ipc>>,
    pub setpoints: Subscriber<Ipc, SetpointMsg, ()>,
    pub listener: Listener<Ipc>,
    pub ticks: Publisher<Ipc, PlantTickMsg, ()>,
    /// The launcher's crash and respawn notices in; departures, rejoins and
    /// restart requests out.
    pub supervision_in: Subscriber<Ipc, SupervisionMsg, ()>,
    pub supervision_out: Publisher<Ipc, SupervisionMsg, ()>,
    /// The recorder's last logged tick (lockstep back-pressure).
    pub recorder_progress: Subscriber<Ipc, RecorderProgressMsg, ()>,
}

impl Ports {
    pub fn open(ns: &Namespace, v: &ValidScenario) -> Result<Ports> {
        let node = ns.node("bess_plant")?;
        Ok(Ports {
            measurements: v
                .ids
                .iter()
                .map(|&id| ns.measurement_publisher(&node, id))
                .collect::<Result<_>>()?,
            wakes: v
                .ids
                .iter()
                .map(|&id| ns.wake_notifier(&node, Some(id)))
                .collect::<Result<_>>()?,
            setpoints: ns.setpoint_subscriber(&node)?,
            listener: ns.wake_listener(&node, None)?,
            ticks: ns.plant_tick_publisher(&node)?,
            supervision_in: ns.supervision_subscriber(&node)?,
            supervision_out: ns.supervision_publisher(&node)?,
            recorder_progress: ns.recorder_progress_subscriber(&node)?,
            node,
        })
    }

    pub fn terminated(&self) -> bool {
        self.node.wait(Duration::ZERO).is_err()
    }
}
