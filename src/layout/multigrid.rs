//! The aggregation hierarchy of the spring graph that `implicit_euler`'s multigrid
//! preconditioner coarsens by (`engine::cpu::solve::multigrid`, `shaders/solve/multigrid.wgsl`).
//!
//! Each level groups the nodes of the level below into aggregates, greedily and in id order: a
//! node none of whose neighbours is taken yet becomes a root and takes them all (on a cloth
//! with shear springs, 3 x 3 blocks of particles); a node left over joins the aggregate of its
//! first neighbour in row order that a root took. The coarse operator is the Galerkin product
//! P^T A P with P piecewise constant (every member's three components to its aggregate's):
//! for A = M + the sum over springs of B (e_a - e_b)(e_a - e_b)^T, P^T A P has the same form,
//! with each aggregate's mass the members' and, between two aggregates, the sum of the blocks
//! of the springs between them. The structure is fixed by the scene; the blocks are summed per
//! solve, in the orders fixed here, so that both engines sum alike.
//!
//! Pinned particles stay in the graph (a scene may release them); a solve leaves them out,
//! from their zero inverse mass, as the fine solve does.

/// A coarse level is kept only while it has at most this fraction of the nodes below it.
const MIN_REDUCTION: f64 = 0.5;
/// Coarsening stops at this many nodes or fewer.
pub const COARSEST_NODES: usize = 16;
/// At most this many coarse levels.
pub const MAX_LEVELS: usize = 8;

/// Words before the levels in [`Hierarchy::gpu_index`]: the level count and where the
/// spring entries' owners start (`MG_HEADER` in WGSL).
pub const HEADER_WORDS: u32 = 2;
/// Words per level in [`Hierarchy::gpu_index`] (`MG_LEVEL_WORDS` in WGSL).
pub const LEVEL_WORDS: u32 = 10;
/// vec4 slots per coarse node in the GPU's `mg` buffer: r, x, t, res, D (2), D^-1 (2) and
/// its own block K (2) (`MG_NODE_SLOTS` in WGSL).
pub const NODE_SLOTS: u32 = 10;

/// Loop trips of a loop over `count` items by 256 threads, with its exit test.
fn trips(count: u32) -> u32 {
    count.div_ceil(crate::layout::dispatch::REDUCE_SIZE) + 1
}

/// One coarse level: its aggregates of the level below and its rows.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Level {
    /// Nodes (aggregates) of this level.
    pub nodes: u32,
    /// Each node of the level below: the aggregate it belongs to.
    pub parent: Vec<u32>,
    /// `members[member_starts[c]..member_starts[c + 1]]`: the nodes below of aggregate c,
    /// ascending.
    pub member_starts: Vec<u32>,
    pub members: Vec<u32>,
    /// Row c of the coarse operator's off-diagonal blocks: `entry_other[k]` for k in
    /// `entry_starts[c]..entry_starts[c + 1]`, the other aggregate, ascending.
    pub entry_starts: Vec<u32>,
    pub entry_other: Vec<u32>,
    /// Entry k's block is the sum of the entries below (spring entries for the first
    /// level, the level below's entries otherwise) `sources[source_starts[k]..
    /// source_starts[k + 1]]`, each from a member of c to a member of `entry_other[k]`,
    /// ordered by the pair they join so that entries (c, d) and (d, c) sum alike.
    pub source_starts: Vec<u32>,
    pub sources: Vec<u32>,
}

impl Level {
    pub fn members(&self, c: usize) -> &[u32] {
        &self.members[self.member_starts[c] as usize..self.member_starts[c + 1] as usize]
    }
    pub fn entries(&self, c: usize) -> std::ops::Range<usize> {
        self.entry_starts[c] as usize..self.entry_starts[c + 1] as usize
    }
    pub fn sources(&self, k: usize) -> &[u32] {
        &self.sources[self.source_starts[k] as usize..self.source_starts[k + 1] as usize]
    }
    /// The most entries in one row.
    pub fn longest_row(&self) -> u32 {
        self.entry_starts
            .windows(2)
            .map(|w| w[1] - w[0])
            .max()
            .unwrap_or(0)
    }
    /// The most members of one aggregate.
    pub fn largest_aggregate(&self) -> u32 {
        self.member_starts
            .windows(2)
            .map(|w| w[1] - w[0])
            .max()
            .unwrap_or(0)
    }
    /// The most sources of one entry.
    pub fn most_sources(&self) -> u32 {
        self.source_starts
            .windows(2)
            .map(|w| w[1] - w[0])
            .max()
            .unwrap_or(0)
    }
}

/// The levels above the particles, finest first (none: the scene does not coarsen, and the
/// solve keeps block Jacobi).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Hierarchy {
    pub levels: Vec<Level>,
}

/// A level's graph: CSR rows of neighbours and, for each entry, the pair it joins (for the
/// sources' order).
struct Graph<'a> {
    starts: &'a [u32],
    other: &'a [u32],
    pair: Vec<(u32, u32)>,
}

impl Hierarchy {
    /// The hierarchy over the CSR spring rows (`offsets`, `other[k]` the other end of entry k,
    /// `spring[k]` its spring's index).
    pub fn build(offsets: &[u32], other: &[u32], spring: &[u32]) -> Hierarchy {
        crate::layout::builds::count(|b| b.hierarchy += 1);
        let mut levels: Vec<Level> = Vec::new();
        let fine = Graph {
            starts: offsets,
            other,
            pair: spring.iter().map(|&s| (s, 0)).collect(),
        };
        let mut below: Option<Level> = None;
        loop {
            let level = {
                let graph = match &below {
                    None => Graph {
                        starts: fine.starts,
                        other: fine.other,
                        pair: fine.pair.clone(),
                    },
                    Some(l) => Graph {
                        starts: &l.entry_starts,
                        other: &l.entry_other,
                        pair: (0..l.nodes as usize)
                            .flat_map(|c| {
                                l.entries(c).map(move |k| {
                                    let d = l.entry_other[k];
                                    (c.min(d as usize) as u32, c.max(d as usize) as u32)
                                })
                            })
                            .collect(),
                    },
                };
                let nodes = graph.starts.len().saturating_sub(1);
                if nodes <= COARSEST_NODES || levels.len() >= MAX_LEVELS {
                    break;
                }
                let level = coarsen(&graph);
                if level.nodes as f64 > MIN_REDUCTION * nodes as f64 {
                    break;
                }
                level
            };
            levels.push(level.clone());
            below = Some(level);
        }
        Hierarchy { levels }
    }

    pub fn is_empty(&self) -> bool {
        self.levels.is_empty()
    }

    /// Whether the GPU can run it over spring rows of at most `row` entries: its build and
    /// its coarse cycle, each in one workgroup, within llvmpipe's loop trips per invocation
    /// (`LOOP_BUDGET`, half of it for the cycle, which the one-workgroup solve runs beside its
    /// own loops). The lowering (`plan::lower`) keeps block Jacobi, on both engines, for one that does
    /// not.
    pub fn fits_one_workgroup(&self, row: u32) -> bool {
        let budget = crate::layout::dispatch::LOOP_BUDGET;
        self.build_trips(row) <= budget && self.cycle_trips() <= budget / 2
    }

    /// The structure as the GPU reads it (`mg_index`): the header (level count, where the
    /// owners start), per level its node count and where its parent, member, entry and
    /// source arrays start in this buffer and its nodes and entries in `mg`
    /// ([`Self::gpu_data_len`]); then the arrays, and each spring entry's row (`offsets`).
    pub fn gpu_index(&self, offsets: &[u32]) -> Vec<u32> {
        let head = (HEADER_WORDS + LEVEL_WORDS * self.levels.len() as u32) as usize;
        let mut out = vec![0u32; head];
        out[0] = self.levels.len() as u32;
        let n = offsets.len().saturating_sub(1);
        let mut data = n as u32;
        for (l, level) in self.levels.iter().enumerate() {
            let b = (HEADER_WORDS + LEVEL_WORDS * l as u32) as usize;
            out[b] = level.nodes;
            for (w, array) in [
                &level.parent,
                &level.member_starts,
                &level.members,
                &level.entry_starts,
                &level.entry_other,
                &level.source_starts,
                &level.sources,
            ]
            .into_iter()
            .enumerate()
            {
                out[b + 1 + w] = out.len() as u32;
                out.extend_from_slice(array);
            }
            out[b + 8] = data;
            data += NODE_SLOTS * level.nodes;
            out[b + 9] = data;
            data += 2 * level.entry_other.len() as u32;
        }
        out[1] = out.len() as u32;
        for i in 0..n {
            for _ in offsets[i]..offsets[i + 1] {
                out.push(i as u32);
            }
        }
        out
    }

    /// vec4s of the GPU's `mg` buffer for `particles` particles: each particle's z, then
    /// per level its nodes' slots and its entries' blocks.
    pub fn gpu_data_len(&self, particles: usize) -> usize {
        particles
            + self
                .levels
                .iter()
                .map(|l| (NODE_SLOTS * l.nodes) as usize + 2 * l.entry_other.len())
                .sum::<usize>()
    }

    /// Loop trips per thread of one `mg_cycle` in one workgroup (every loop trip and exit
    /// test, as `shaders/solve/multigrid.wgsl` runs them; an upper bound).
    pub fn cycle_trips(&self) -> u32 {
        let Some(top) = self.levels.first() else {
            return 0;
        };
        let sweeps = crate::layout::solve::MG_SWEEPS;
        let mut total = trips(top.nodes) * (top.largest_aggregate() + 1) + 1;
        for (l, level) in self.levels.iter().enumerate() {
            let rows = trips(level.nodes) * (level.longest_row() + 1);
            total += trips(level.nodes) + 1;
            if l + 1 == self.levels.len() {
                total += sweeps * (rows + 1);
            } else {
                let next = &self.levels[l + 1];
                total += rows + trips(next.nodes) * (next.largest_aggregate() + 1) + 2;
                // Its way up: the correction, then the post-smoothing.
                total += trips(level.nodes) + rows + 2;
            }
        }
        total
    }

    /// Loop trips per thread of one `mg_build` in one workgroup, over spring rows of at most
    /// `row` entries (an upper bound, as [`Self::cycle_trips`]).
    pub fn build_trips(&self, row: u32) -> u32 {
        let mut total = 1;
        for (l, level) in self.levels.iter().enumerate() {
            let members = level.largest_aggregate() + 1;
            let below_row = if l == 0 {
                row
            } else {
                self.levels[l - 1].longest_row()
            };
            let per_node = 2 * members
                + 2 * members * (below_row + 1)
                + (level.longest_row() + 1) * (level.most_sources() + 1);
            total += trips(level.nodes) * per_node + 1;
        }
        total
    }
}

/// One level over `graph`: the greedy aggregates, and the coarse rows with their sources.
fn coarsen(graph: &Graph) -> Level {
    let n = graph.starts.len() - 1;
    let row = |i: usize| graph.starts[i] as usize..graph.starts[i + 1] as usize;
    const NONE: u32 = u32::MAX;
    let mut parent = vec![NONE; n];
    let mut count = 0u32;
    for i in 0..n {
        if parent[i] == NONE && row(i).all(|k| parent[graph.other[k] as usize] == NONE) {
            parent[i] = count;
            for k in row(i) {
                parent[graph.other[k] as usize] = count;
            }
            count += 1;
        }
    }
    let roots = parent.clone();
    for (i, p) in parent.iter_mut().enumerate() {
        if *p == NONE {
            // Every neighbour free at i's turn would have made it a root.
            let k = row(i)
                .find(|&k| roots[graph.other[k] as usize] != NONE)
                .expect("a left-over node has a neighbour a root took");
            *p = roots[graph.other[k] as usize];
        }
    }
    let nodes = count as usize;
    let mut member_starts = vec![0u32; nodes + 1];
    for &p in &parent {
        member_starts[p as usize + 1] += 1;
    }
    for c in 0..nodes {
        member_starts[c + 1] += member_starts[c];
    }
    let mut fill = member_starts.clone();
    let mut members = vec![0u32; n];
    for (i, &p) in parent.iter().enumerate() {
        members[fill[p as usize] as usize] = i as u32;
        fill[p as usize] += 1;
    }
    // Coarse entries: each entry below between two aggregates, grouped by (c, d), sources
    // ordered by the pair they join (then by index, for parallel springs).
    let mut links: Vec<(u32, u32, (u32, u32), u32)> = Vec::new();
    for i in 0..n {
        for k in row(i) {
            let (c, d) = (parent[i], parent[graph.other[k] as usize]);
            if c != d {
                links.push((c, d, graph.pair[k], k as u32));
            }
        }
    }
    links.sort_unstable();
    let mut entry_starts = vec![0u32; nodes + 1];
    let mut entry_other = Vec::new();
    let mut source_starts = vec![0u32];
    let mut sources = Vec::new();
    let mut last: Option<(u32, u32)> = None;
    for &(c, d, _, k) in &links {
        if last != Some((c, d)) {
            if last.is_some() {
                source_starts.push(sources.len() as u32);
            }
            entry_other.push(d);
            entry_starts[c as usize + 1] += 1;
            last = Some((c, d));
        }
        sources.push(k);
    }
    if last.is_some() {
        source_starts.push(sources.len() as u32);
    }
    for c in 0..nodes {
        entry_starts[c + 1] += entry_starts[c];
    }
    Level {
        nodes: count,
        parent,
        member_starts,
        members,
        entry_starts,
        entry_other,
        source_starts,
        sources,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The CSR rows of an nu x nv grid with structural and shear springs.
    fn cloth(nu: u32, nv: u32) -> (Vec<u32>, Vec<u32>, Vec<u32>) {
        let id = |i: u32, j: u32| j * nu + i;
        let mut springs = Vec::new();
        for j in 0..nv {
            for i in 0..nu {
                if i + 1 < nu {
                    springs.push((id(i, j), id(i + 1, j)));
                }
                if j + 1 < nv {
                    springs.push((id(i, j), id(i, j + 1)));
                }
                if i + 1 < nu && j + 1 < nv {
                    springs.push((id(i, j), id(i + 1, j + 1)));
                    springs.push((id(i + 1, j), id(i, j + 1)));
                }
            }
        }
        csr((nu * nv) as usize, &springs)
    }

    /// The CSR rows of `springs` over n particles, as `plan::Springs::of` fills them: each
    /// entry's other end and its spring.
    fn csr(n: usize, springs: &[(u32, u32)]) -> (Vec<u32>, Vec<u32>, Vec<u32>) {
        let mut offsets = vec![0u32; n + 1];
        for &(a, b) in springs {
            offsets[a as usize + 1] += 1;
            offsets[b as usize + 1] += 1;
        }
        for i in 0..n {
            offsets[i + 1] += offsets[i];
        }
        let mut fill = offsets.clone();
        let mut other = vec![0; 2 * springs.len()];
        let mut spring = vec![0; 2 * springs.len()];
        for (s, &(a, b)) in springs.iter().enumerate() {
            for (me, o) in [(a, b), (b, a)] {
                other[fill[me as usize] as usize] = o;
                spring[fill[me as usize] as usize] = s as u32;
                fill[me as usize] += 1;
            }
        }
        (offsets, other, spring)
    }

    #[test]
    fn a_cloth_coarsens_by_three_by_three_blocks() {
        let (offsets, other, spring) = cloth(64, 64);
        let h = Hierarchy::build(&offsets, &other, &spring);
        let nodes: Vec<u32> = h.levels.iter().map(|l| l.nodes).collect();
        // Roots at columns and rows 0, 3, ..., 63: 22 x 22 aggregates, 2 x 2 at the
        // corners, 3 x 3 inside; and coarser alike.
        assert_eq!(nodes[0], 484);
        assert!(nodes.len() >= 2 && nodes[1] <= 64 && *nodes.last().unwrap() <= 16);
        let first = &h.levels[0];
        assert_eq!(first.members(0), &[0, 1, 64, 65]);
        assert_eq!(first.members(1), &[2, 3, 4, 66, 67, 68]);
        assert_eq!(
            first.members(23),
            &[130, 131, 132, 194, 195, 196, 258, 259, 260]
        );
        for l in &h.levels {
            // Every node below in exactly one aggregate.
            let mut seen = vec![0; l.parent.len()];
            for c in 0..l.nodes as usize {
                for &m in l.members(c) {
                    assert_eq!(l.parent[m as usize], c as u32);
                    seen[m as usize] += 1;
                }
            }
            assert!(seen.iter().all(|&s| s == 1));
            // Entries come in pairs (c, d), (d, c) with the same sources' pairs.
            for c in 0..l.nodes as usize {
                for k in l.entries(c) {
                    let d = l.entry_other[k] as usize;
                    assert_ne!(c, d);
                    let back = l.entries(d).find(|&j| l.entry_other[j] as usize == c);
                    let back = back.expect("symmetric rows");
                    assert_eq!(l.sources(k).len(), l.sources(back).len());
                }
            }
        }
    }

    #[test]
    fn isolated_particles_do_not_coarsen() {
        let offsets = vec![0u32; 101];
        let h = Hierarchy::build(&offsets, &[], &[]);
        assert!(h.is_empty());
    }

    #[test]
    fn a_chain_coarsens_by_threes() {
        let n = 90u32;
        let springs: Vec<(u32, u32)> = (0..n - 1).map(|i| (i, i + 1)).collect();
        let (offsets, other, spring) = csr(n as usize, &springs);
        let h = Hierarchy::build(&offsets, &other, &spring);
        assert_eq!(h.levels[0].nodes, 30);
        assert_eq!(h.levels[0].members(0), &[0, 1]);
        assert_eq!(h.levels[0].members(1), &[2, 3, 4]);
    }
}
