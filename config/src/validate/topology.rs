//! The communication graph: `graph.edges` resolved from battery ids to indices
//! (no unknown batteries, self-loops or duplicate edges) and connected.

use super::Problems;
use crate::graph::Graph;
use crate::schema::GraphConfig;

/// The batteries and edges the later checks refer to.
pub(super) struct Topology {
    /// Battery ids by index (file order, duplicates kept).
    pub ids: Vec<u32>,
    /// The valid edges as `(min, max)` battery indices, in file order.
    pub edges: Vec<(usize, usize)>,
}

impl Topology {
    /// Index of the first battery with this id.
    pub fn index_of(&self, id: u32) -> Option<usize> {
        self.ids.iter().position(|&x| x == id)
    }
    /// Index in [`Topology::edges`] of the edge between two battery ids.
    pub fn edge_between_ids(&self, a: u32, b: u32) -> Option<usize> {
        match (self.index_of(a), self.index_of(b)) {
            (Some(ia), Some(ib)) => crate::graph::edge_between(&self.edges, ia, ib),
            _ => None,
        }
    }
}

/// Resolves `graph.edges` against the battery ids, reporting every edge that names
/// an unknown battery, loops on one battery or repeats an earlier edge.
pub(super) fn check_edges(p: &mut Problems, graph: &GraphConfig, ids: Vec<u32>) -> Topology {
    let mut topology = Topology {
        ids,
        edges: Vec::new(),
    };
    for (e, &[a, b]) in graph.edges.iter().enumerate() {
        let field = format!("graph.edges[{e}]");
        let value = format!("[{a}, {b}]");
        match (topology.index_of(a), topology.index_of(b)) {
            (Some(ia), Some(ib)) => {
                let edges = &mut topology.edges;
                if ia == ib {
                    p.add(
                        field,
                        value,
                        "self-loop: an edge needs two distinct batteries",
                    );
                } else if edges.contains(&(ia.min(ib), ia.max(ib))) {
                    p.add(field, value, "duplicate edge");
                } else {
                    edges.push((ia.min(ib), ia.max(ib)));
                }
            }
            (ia, _) => {
                let unknown = if ia.is_none() { a } else { b };
                p.add(field, value, format!("battery {unknown} does not exist"));
            }
        }
    }
    topology
}

/// The graph of the valid edges must be connected; the problem lists its components
/// by battery id.
pub(super) fn check_connected(
    p: &mut Problems,
    graph: &Graph,
    topology: &Topology,
    config: &GraphConfig,
) {
    if !graph.is_connected() {
        let comps: Vec<Vec<u32>> = graph
            .components()
            .iter()
            .map(|c| c.iter().map(|&v| topology.ids[v]).collect())
            .collect();
        p.add(
            "graph.edges",
            format!("{:?}", config.edges),
            format!("the graph is disconnected; components {comps:?}"),
        );
    }
}
