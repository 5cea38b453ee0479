//! The greedy colouring of the spring graph that `block_descent` sweeps by: particles of one
//! colour share no spring, so each colour's particles can take their block step at once, in
//! parallel, reading only other colours' positions.

/// The particles in colour order, and where each colour starts.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Colouring {
    /// Particle ids, colour by colour, ascending within a colour.
    pub order: Vec<u32>,
    /// `order[starts[c]..starts[c + 1]]` is colour c; `starts.len()` is the colour count + 1.
    pub starts: Vec<u32>,
}

impl Colouring {
    /// Deterministic greedy colouring over the CSR spring rows (`offsets`, and the other end
    /// of each entry): particle by particle in id order, the least colour none of its
    /// neighbours holds. A particle with no spring takes colour 0.
    pub fn greedy(offsets: &[u32], other: impl Fn(usize) -> u32) -> Colouring {
        crate::layout::builds::count(|b| b.colouring += 1);
        let n = offsets.len().saturating_sub(1);
        let mut colour = vec![u32::MAX; n];
        let mut taken: Vec<bool> = Vec::new();
        let mut count = 0u32;
        for i in 0..n {
            taken.clear();
            taken.resize(count as usize + 1, false);
            for k in offsets[i]..offsets[i + 1] {
                let c = colour[other(k as usize) as usize];
                if c != u32::MAX {
                    taken[c as usize] = true;
                }
            }
            let c = taken.iter().position(|t| !t).unwrap_or(taken.len()) as u32;
            colour[i] = c;
            count = count.max(c + 1);
        }
        let mut starts = vec![0u32; count as usize + 1];
        for &c in &colour {
            starts[c as usize + 1] += 1;
        }
        for c in 0..count as usize {
            starts[c + 1] += starts[c];
        }
        let mut next = starts.clone();
        let mut order = vec![0u32; n];
        for (i, &c) in colour.iter().enumerate() {
            order[next[c as usize] as usize] = i as u32;
            next[c as usize] += 1;
        }
        Colouring { order, starts }
    }

    pub fn colours(&self) -> usize {
        self.starts.len().saturating_sub(1)
    }

    /// The ids of colour `c`.
    pub fn colour(&self, c: usize) -> &[u32] {
        &self.order[self.starts[c] as usize..self.starts[c + 1] as usize]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 3 x 3 grid with structural and shear springs (the king's graph) takes 4 colours, the
    /// least it can (a 2 x 2 block is a clique), and no spring joins two particles of one
    /// colour.
    #[test]
    fn greedy_colours_a_cloth_grid_in_four() {
        let n = 3usize;
        let id = |i: usize, j: usize| (j * n + i) as u32;
        let mut rows: Vec<Vec<u32>> = vec![Vec::new(); n * n];
        for j in 0..n {
            for i in 0..n {
                for (di, dj) in [(1i64, 0i64), (0, 1), (1, 1), (-1, 1)] {
                    let (a, b) = (i as i64 + di, j as i64 + dj);
                    if (0..n as i64).contains(&a) && (0..n as i64).contains(&b) {
                        let (p, q) = (id(i, j), id(a as usize, b as usize));
                        rows[p as usize].push(q);
                        rows[q as usize].push(p);
                    }
                }
            }
        }
        let mut offsets = vec![0u32];
        let mut others = Vec::new();
        for r in &rows {
            others.extend_from_slice(r);
            offsets.push(others.len() as u32);
        }
        let c = Colouring::greedy(&offsets, |k| others[k]);
        assert_eq!(c.colours(), 4);
        let mut of = vec![0usize; n * n];
        for k in 0..c.colours() {
            for &i in c.colour(k) {
                of[i as usize] = k;
            }
        }
        for (i, r) in rows.iter().enumerate() {
            for &q in r {
                assert_ne!(of[i], of[q as usize], "spring {i}-{q} within one colour");
            }
        }
        let mut all = c.order.clone();
        all.sort();
        assert_eq!(all, (0..(n * n) as u32).collect::<Vec<_>>());
    }
}
