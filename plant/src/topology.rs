//! Which buses are on the network and which communication links are up, driven by
//! the scenario's timeline. A link carries traffic only if it is not down and both
//! ends are connected and alive.

use bess_config::{EventAction, ValidScenario};

/// A communication link changed state (both ends must be told).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TopologyChange {
    /// Battery ids of the two ends, low first.
    pub a: u32,
    pub b: u32,
    pub up: bool,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Topology {
    ids: Vec<u32>,
    /// Edges as battery indices, like `ValidScenario::graph.edges()`.
    edges: Vec<(usize, usize)>,
    link_down: Vec<bool>,
    isolated: Vec<bool>,
    killed: Vec<bool>,
    effective: Vec<bool>,
}

impl Topology {
    /// Everything up.
    pub fn new(v: &ValidScenario) -> Topology {
        let m = v.graph.edges().len();
        Topology {
            ids: v.ids.clone(),
            edges: v.graph.edges().to_vec(),
            link_down: vec![false; m],
            isolated: vec![false; v.len()],
            killed: vec![false; v.len()],
            effective: vec![true; m],
        }
    }

    pub fn is_connected(&self, i: usize) -> bool {
        !self.isolated[i]
    }
    pub fn is_alive(&self, i: usize) -> bool {
        !self.killed[i]
    }
    /// Effective state of every edge, indexed like the graph's edges.
    pub fn links_up(&self) -> &[bool] {
        &self.effective
    }
    /// Batteries that take part in the network's estimation: connected and alive.
    pub fn participating(&self) -> Vec<bool> {
        (0..self.ids.len())
            .map(|i| !self.isolated[i] && !self.killed[i])
            .collect()
    }

    /// Applies one timeline action (validated beforehand) and appends the resulting
    /// link changes to `changes`.
    pub fn apply(
        &mut self,
        action: EventAction,
        battery: Option<usize>,
        link: Option<usize>,
        changes: &mut Vec<TopologyChange>,
    ) {
        match (action, battery, link) {
            (EventAction::Isolate, Some(i), _) => self.isolated[i] = true,
            (EventAction::Restore, Some(i), _) => self.isolated[i] = false,
            (EventAction::Kill, Some(i), _) => self.killed[i] = true,
            (EventAction::Restart, Some(i), _) => self.killed[i] = false,
            (EventAction::LinkDown, _, Some(l)) => self.link_down[l] = true,
            (EventAction::LinkUp, _, Some(l)) => self.link_down[l] = false,
            _ => return,
        }
        for (l, &(a, b)) in self.edges.iter().enumerate() {
            let up = !self.link_down[l]
                && !self.isolated[a]
                && !self.isolated[b]
                && !self.killed[a]
                && !self.killed[b];
            if up != self.effective[l] {
                self.effective[l] = up;
                changes.push(TopologyChange {
                    a: self.ids[a],
                    b: self.ids[b],
                    up,
                });
            }
        }
    }
}
