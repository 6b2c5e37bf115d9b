//! The undirected communication graph and the facts the paper's bounds need:
//! hop distances, diameter `Diam(G)` (Theorem 1), the Laplacian's largest
//! eigenvalue `λmax(L)` (step limit, self-trigger rule) and the exact
//! steady-state factor `max_i (1/n)·Σ_j dist(i, j)`.

use nalgebra::DMatrix;

/// An undirected graph over vertex indices `0..n`.
#[derive(Debug, Clone, PartialEq)]
pub struct Graph {
    n: usize,
    /// Sorted neighbour lists.
    adjacency: Vec<Vec<usize>>,
    /// Each undirected edge once, as `(low, high)`, in input order.
    edges: Vec<(usize, usize)>,
}

impl Graph {
    /// Builds a graph; duplicate edges and self-loops must be rejected beforehand.
    pub fn new(n: usize, edges: &[(usize, usize)]) -> Graph {
        let mut adjacency = vec![Vec::new(); n];
        let mut list = Vec::with_capacity(edges.len());
        for &(a, b) in edges {
            adjacency[a].push(b);
            adjacency[b].push(a);
            list.push((a.min(b), a.max(b)));
        }
        for neighbours in &mut adjacency {
            neighbours.sort_unstable();
        }
        Graph {
            n,
            adjacency,
            edges: list,
        }
    }

    pub fn len(&self) -> usize {
        self.n
    }
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }
    pub fn edges(&self) -> &[(usize, usize)] {
        &self.edges
    }
    pub fn neighbours(&self, i: usize) -> &[usize] {
        &self.adjacency[i]
    }

    /// The index of the edge joining batteries `i` and `j` (file order), if any.
    pub fn edge_between(&self, i: usize, j: usize) -> Option<usize> {
        edge_between(&self.edges, i, j)
    }

    /// Hop distances from `source` (`None` = unreachable), by breadth-first search.
    pub fn distances_from(&self, source: usize) -> Vec<Option<usize>> {
        let mut dist = vec![None; self.n];
        let mut queue = std::collections::VecDeque::new();
        dist[source] = Some(0);
        queue.push_back(source);
        while let Some(v) = queue.pop_front() {
            let d = dist[v].unwrap_or(0);
            for &w in &self.adjacency[v] {
                if dist[w].is_none() {
                    dist[w] = Some(d + 1);
                    queue.push_back(w);
                }
            }
        }
        dist
    }

    pub fn is_connected(&self) -> bool {
        self.n == 0 || self.distances_from(0).iter().all(Option::is_some)
    }

    /// Connected components, each a sorted list of vertices, ordered by first vertex.
    pub fn components(&self) -> Vec<Vec<usize>> {
        let mut seen = vec![false; self.n];
        let mut out = Vec::new();
        for s in 0..self.n {
            if seen[s] {
                continue;
            }
            let comp: Vec<usize> = self
                .distances_from(s)
                .iter()
                .enumerate()
                .filter_map(|(v, d)| d.map(|_| v))
                .collect();
            for &v in &comp {
                seen[v] = true;
            }
            out.push(comp);
        }
        out
    }

    /// `Diam(G)`: the longest shortest path; `None` if disconnected.
    pub fn diameter(&self) -> Option<usize> {
        let mut diam = 0;
        for s in 0..self.n {
            for d in self.distances_from(s) {
                diam = diam.max(d?);
            }
        }
        Some(diam)
    }

    /// `max_i (1/n)·Σ_j dist(i, j)`: the exact factor of ρ∞ bounding
    /// `|x̂_i − mean(x̂)|` when every edge satisfies `|δ_l| ≤ ρ∞`. `None` if disconnected.
    pub fn mean_distance_factor(&self) -> Option<f64> {
        let mut worst: f64 = 0.0;
        for s in 0..self.n {
            let mut sum = 0usize;
            for d in self.distances_from(s) {
                sum += d?;
            }
            worst = worst.max(sum as f64 / self.n as f64);
        }
        Some(worst)
    }

    /// The graph Laplacian `L = D − A`.
    pub fn laplacian(&self) -> DMatrix<f64> {
        let mut l = DMatrix::<f64>::zeros(self.n, self.n);
        for &(a, b) in &self.edges {
            l[(a, a)] += 1.0;
            l[(b, b)] += 1.0;
            l[(a, b)] -= 1.0;
            l[(b, a)] -= 1.0;
        }
        l
    }

    /// `λmax(L)`, the largest Laplacian eigenvalue (0 for an edgeless graph).
    pub fn laplacian_max_eigenvalue(&self) -> f64 {
        if self.n == 0 {
            return 0.0;
        }
        self.laplacian()
            .symmetric_eigenvalues()
            .iter()
            .fold(0.0_f64, |m, &v| m.max(v))
    }

    /// The subgraph induced by `keep[v] == true` with only the edges in `edge_up`
    /// (indexed like [`Graph::edges`]), re-indexed densely; also returns the map
    /// from new to old vertex indices.
    pub fn active_subgraph(&self, keep: &[bool], edge_up: &[bool]) -> (Graph, Vec<usize>) {
        let old: Vec<usize> = (0..self.n).filter(|&v| keep[v]).collect();
        let mut new_of = vec![usize::MAX; self.n];
        for (i, &v) in old.iter().enumerate() {
            new_of[v] = i;
        }
        let edges: Vec<(usize, usize)> = self
            .edges
            .iter()
            .zip(edge_up)
            .filter(|(&(a, b), &up)| up && keep[a] && keep[b])
            .map(|(&(a, b), _)| (new_of[a], new_of[b]))
            .collect();
        (Graph::new(old.len(), &edges), old)
    }
}

/// The index in `edges` (each stored as `(min, max)`) of the edge joining `i` and
/// `j`: the one lookup of an undirected edge.
pub fn edge_between(edges: &[(usize, usize)], i: usize, j: usize) -> Option<usize> {
    edges.iter().position(|&e| e == (i.min(j), i.max(j)))
}

/// The link mask a battery's measurement carries: bit `p − 1` set ⇔ the link to
/// neighbour `p` carries traffic this tick (battery ids are 1..=64). The one
/// encoder of that rule; the agent's driver decodes with it.
pub fn link_bit(peer: u32) -> u64 {
    1u64 << (peer - 1)
}

/// The mask with every link to `neighbours` up.
pub fn all_links_up(neighbours: &[u32]) -> u64 {
    neighbours.iter().fold(0, |mask, &p| mask | link_bit(p))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn path(n: usize) -> Graph {
        let e: Vec<_> = (0..n - 1).map(|i| (i, i + 1)).collect();
        Graph::new(n, &e)
    }
    fn ring(n: usize) -> Graph {
        let e: Vec<_> = (0..n).map(|i| (i, (i + 1) % n)).collect();
        Graph::new(n, &e)
    }

    #[test]
    fn path_of_four_facts() {
        let g = path(4);
        assert_eq!(g.diameter(), Some(3));
        // λmax of the path P4 Laplacian is 2 + √2.
        assert!((g.laplacian_max_eigenvalue() - (2.0 + 2f64.sqrt())).abs() < 1e-12);
        // From an end vertex: (0+1+2+3)/4 = 1.5.
        assert!((g.mean_distance_factor().unwrap() - 1.5).abs() < 1e-12);
        assert!(g.is_connected());
    }

    #[test]
    fn ring_facts() {
        let g = ring(12);
        assert_eq!(g.diameter(), Some(6));
        assert!((g.laplacian_max_eigenvalue() - 4.0).abs() < 1e-9);
        // Σ_j dist = 2·(1+..+5) + 6 = 36, /12 = 3.
        assert!((g.mean_distance_factor().unwrap() - 3.0).abs() < 1e-12);
    }

    #[test]
    fn disconnected_is_detected() {
        let g = Graph::new(4, &[(0, 1), (2, 3)]);
        assert!(!g.is_connected());
        assert_eq!(g.diameter(), None);
        assert_eq!(g.components(), vec![vec![0, 1], vec![2, 3]]);
    }

    #[test]
    fn active_subgraph_drops_isolated_vertex() {
        let g = path(4);
        let (sub, map) = g.active_subgraph(&[false, true, true, true], &[true, true, true]);
        assert_eq!(map, vec![1, 2, 3]);
        assert_eq!(sub.diameter(), Some(2));
    }
}
