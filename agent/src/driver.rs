//! What an agent does around the pure [`Agent::step`], without any I/O, so the
//! `bess-agent` process, the in-process simulator and the offline `replay verify`
//! run the very same code: link changes from the plant's link mask, the step
//! itself, and the lossy-link schedule (which messages go on the wire at which
//! tick, how often).

use crate::{Agent, AgentConfig, EdgeMessage, LinkChange, Measurement, StepInput, StepOutput};
pub use bess_config::graph::{all_links_up, link_bit};

/// One agent process's state around its [`Agent`].
#[derive(Debug, Clone)]
pub struct StepDriver {
    agent: Agent,
    neighbours: Vec<u32>,
    /// The link mask of the previous step (`None`: not stepped yet).
    prev_mask: Option<u64>,
    /// Messages held back by a lossy link, with the tick they go on the wire.
    delayed: Vec<(u64, EdgeMessage)>,
    links: Vec<LinkChange>,
    /// The last step's output.
    pub out: StepOutput,
    /// The messages that go on the wire at the last step's tick, in send order.
    pub wire: Vec<EdgeMessage>,
}

impl StepDriver {
    pub fn new(config: AgentConfig) -> StepDriver {
        StepDriver {
            neighbours: config.neighbours.clone(),
            agent: Agent::new(config),
            prev_mask: None,
            delayed: Vec::new(),
            links: Vec::new(),
            out: StepOutput::default(),
            wire: Vec::new(),
        }
    }

    pub fn neighbours(&self) -> &[u32] {
        &self.neighbours
    }

    /// The agent it drives.
    pub fn agent(&self) -> &Agent {
        &self.agent
    }

    /// One step at `tick` (sim time `time`, h) on the plant's measurement and link
    /// mask, with the messages applied at that tick.
    pub fn step(
        &mut self,
        tick: u64,
        time: f64,
        measurement: Measurement,
        links_up: u64,
        inbox: &[EdgeMessage],
    ) {
        if self.prev_mask.is_none() && tick == 0 {
            // Started with the run: every link up, as `Agent::new` assumes.
            self.prev_mask = Some(all_links_up(&self.neighbours));
        }
        link_changes(&self.neighbours, self.prev_mask, links_up, &mut self.links);
        self.prev_mask = Some(links_up);
        let input = StepInput {
            tick,
            time,
            measurement,
            links: &self.links,
            inbox,
        };
        self.agent.step(&input, &mut self.out);
        // Lossy links: the transport's verdict decides when (and how often) a
        // message goes on the wire; delayed ones wait here.
        for (msg, v) in self.out.messages.iter().zip(&self.out.verdicts) {
            for _ in 0..v.copies {
                self.delayed.push((tick + v.delay_ticks, *msg));
            }
        }
        self.wire.clear();
        let mut i = 0;
        while i < self.delayed.len() {
            if self.delayed[i].0 <= tick {
                self.wire.push(self.delayed.remove(i).1);
            } else {
                i += 1;
            }
        }
    }
}

/// Link changes from the plant's link mask: the diff against the previous tick, or,
/// for an agent (re)started mid-run, the full state of every link.
pub fn link_changes(neighbours: &[u32], prev: Option<u64>, now: u64, out: &mut Vec<LinkChange>) {
    out.clear();
    for &peer in neighbours {
        let bit = link_bit(peer);
        let up = now & bit != 0;
        match prev {
            Some(p) if (p & bit != 0) == up => {}
            _ => out.push(if up {
                LinkChange::Up { peer }
            } else {
                LinkChange::Down { peer }
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn link_changes_from_masks() {
        let mut out = Vec::new();
        // Tick-0 start: all up, nothing changes.
        link_changes(&[1, 3], Some(0b101), 0b101, &mut out);
        assert!(out.is_empty());
        link_changes(&[1, 3], Some(0b101), 0b001, &mut out);
        assert_eq!(out, vec![LinkChange::Down { peer: 3 }]);
        // Restarted mid-run: the full state.
        link_changes(&[1, 3], None, 0b100, &mut out);
        assert_eq!(
            out,
            vec![LinkChange::Down { peer: 1 }, LinkChange::Up { peer: 3 }]
        );
    }
}
