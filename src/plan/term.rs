//! The force terms as data: each term's row ([`Term`]: its bit in [`Terms`], its name, its
//! WGSL files, the call a generated kernel makes, the buffers it reads), in the one order
//! every path sums them ([`TERMS`]). The plan's force passes (`Pass::Term`), the CPU's
//! dispatch, the GPU's generated kernels and their bindings are all read from these rows:
//! adding a term is its row, its WGSL file, its CPU function and its scene section.

use super::buffer::Buffer;

/// The force terms of a stage, as a set (in the plan's order when evaluated).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct Terms(u8);

impl Terms {
    pub const GRAVITY: Terms = Terms(1);
    pub const ATTRACTORS: Terms = Terms(2);
    pub const DRAG: Terms = Terms(4);
    pub const SPRINGS: Terms = Terms(8);
    pub const CONTACT: Terms = Terms(16);
    pub const INTERACTION: Terms = Terms(32);
    /// `wcsph`'s force from the planes as mirrored walls.
    pub const WALLS: Terms = Terms(64);
    /// Every term, in the order a stage evaluates them ([`TERMS`]'s order).
    pub const ORDER: [Terms; 7] = {
        let mut out = [Terms(0); 7];
        let mut k = 0;
        while k < TERMS.len() {
            out[k] = TERMS[k].set;
            k += 1;
        }
        out
    };
    /// The terms that read other particles' state of the same stage.
    pub const READS_OTHERS: Terms = Terms(8 | 32 | 64);
    pub fn contains(self, t: Terms) -> bool {
        self.0 & t.0 == t.0
    }
    pub fn with(self, t: Terms) -> Terms {
        Terms(self.0 | t.0)
    }
    pub fn is_empty(self) -> bool {
        self.0 == 0
    }
    /// Every term of `self` is one of `set`'s.
    pub fn within(self, set: Terms) -> bool {
        self.0 & !set.0 == 0
    }
    /// Each term of the set on its own, in [`Terms::ORDER`].
    pub fn each(self) -> impl Iterator<Item = Terms> {
        Terms::ORDER.into_iter().filter(move |t| self.contains(*t))
    }
    /// The bits, for a generated kernel's name.
    pub fn bits(self) -> u8 {
        self.0
    }
}

/// A force term's facts, one row each, in the order every path sums them: its bit in
/// [`Terms`] (its pass is `Pass::Term` of that bit), the pass's name (its WGSL function's
/// file stem and its CPU function's), the shader files its function needs, the call a generated kernel makes on particle `p` (index
/// `i`) with the force so far `f`, and the buffers it binds beyond `params`, `particles` and
/// `forces`. The plan's passes and buffers, and the GPU's generated kernels (their files,
/// bindings and calls), are read from here.
#[derive(Clone, Copy, Debug)]
pub struct Term {
    pub set: Terms,
    /// The pass's name: its WGSL function's file stem, its CPU function's name.
    pub name: &'static str,
    pub files: &'static [&'static str],
    pub call: &'static str,
    pub reads: &'static [Buffer],
}

/// The force terms ([`Term`]): gravity, attractors, drag, springs, interaction, the walls of
/// `wcsph`, then the plane contact, which acts on the sum of the others.
pub const TERMS: [Term; 7] = [
    Term {
        set: Terms::GRAVITY,
        name: "accumulate_gravity",
        files: &["accumulate_gravity"],
        call: "gravity_force(p, f)",
        reads: &[],
    },
    Term {
        set: Terms::ATTRACTORS,
        name: "accumulate_attractors",
        files: &["accumulate_attractors"],
        call: "attractor_force(p, f)",
        reads: &[Buffer::Attractors],
    },
    Term {
        set: Terms::DRAG,
        name: "accumulate_drag",
        files: &["accumulate_drag"],
        call: "drag_force(p, f)",
        reads: &[],
    },
    Term {
        set: Terms::SPRINGS,
        name: "accumulate_springs",
        files: &["accumulate_springs"],
        call: "spring_force(i, p, f)",
        reads: &[Buffer::SpringOffsets, Buffer::SpringEntries],
    },
    Term {
        set: Terms::INTERACTION,
        name: "accumulate_interaction",
        files: &[
            "grid_cells",
            "neighbours",
            "wcsph",
            "accumulate_interaction",
        ],
        call: "interaction_force(i, p, f)",
        reads: &[
            Buffer::Interaction,
            Buffer::GridCells,
            Buffer::GridStarts,
            Buffer::GridIds,
            Buffer::Density,
        ],
    },
    Term {
        set: Terms::WALLS,
        name: "accumulate_walls",
        files: &[
            "grid_cells",
            "neighbours",
            "plane",
            "wcsph",
            "accumulate_walls",
        ],
        call: "walls_force(i, p, f)",
        reads: &[
            Buffer::Planes,
            Buffer::Interaction,
            Buffer::GridCells,
            Buffer::GridStarts,
            Buffer::GridIds,
            Buffer::Density,
        ],
    },
    Term {
        set: Terms::CONTACT,
        name: "apply_plane_contact",
        // With the files of the scene's planes (`engine::gpu::wgsl`, by `Fixed`).
        files: &["apply_plane_contact"],
        call: "contact_force(p, f)",
        reads: &[Buffer::Planes],
    },
];

impl Term {
    /// The row of one term (a set of one).
    pub fn row(term: Terms) -> &'static Term {
        TERMS
            .iter()
            .find(|t| t.set == term)
            .expect("a single term has a row")
    }

    /// The buffers its pass binds, in binding order.
    pub fn buffers(&self) -> Vec<Buffer> {
        let mut out = vec![Buffer::Params, Buffer::Particles, Buffer::Forces];
        out.extend_from_slice(self.reads);
        out.sort();
        out
    }
}
