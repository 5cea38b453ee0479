//! How a stage's passes group into one kernel: the integrator stages, the set of force terms a
//! fused kernel evaluates, and `fuse`, which groups a list of passes.

use super::{Buffer, Pass};
use crate::scene::Integrator;

/// One stage of an integrator: the force passes before it evaluate f(y) at the stage's state.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Stage {
    pub integrator: Integrator,
    /// 0-based stage within the step, < `integrator.stages()`.
    pub index: u32,
}

impl Stage {
    /// The WGSL entry point in `shaders/integrate.wgsl`.
    pub fn entry_point(self) -> String {
        if self.integrator.stages() == 1 && self.index == 0 {
            format!("integrate_{}", self.integrator.name())
        } else {
            format!("integrate_{}_{}", self.integrator.name(), self.index)
        }
    }
}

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
    /// Every term, in the order a stage evaluates them ([`TERMS`]'s order).
    pub const ORDER: [(Terms, Pass); 6] = {
        let mut out = [(Terms(0), Pass::ClearForces); 6];
        let mut k = 0;
        while k < TERMS.len() {
            out[k] = (TERMS[k].set, TERMS[k].pass);
            k += 1;
        }
        out
    };
    /// The terms that read other particles' state of the same stage.
    pub const READS_OTHERS: Terms = Terms(8 | 32);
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
    /// The term a force pass evaluates.
    pub fn of(pass: Pass) -> Option<Terms> {
        Terms::ORDER
            .iter()
            .find(|(_, p)| *p == pass)
            .map(|(t, _)| *t)
    }
    /// The passes of these terms, in order.
    pub fn passes(self) -> Vec<Pass> {
        Terms::ORDER
            .iter()
            .filter(|(t, _)| self.contains(*t))
            .map(|(_, p)| *p)
            .collect()
    }
}

/// A force term's facts, one row each, in the order every path sums them: its bit in
/// [`Terms`], its pass and that pass's name (its WGSL function's file stem), the
/// shader files its function needs, the call a generated kernel makes on particle `p` (index
/// `i`) with the force so far `f`, and the buffers it binds beyond `params`, `particles` and
/// `forces`. The plan's passes and buffers, and the GPU's generated kernels (their files,
/// bindings and calls), are read from here.
#[derive(Clone, Copy, Debug)]
pub struct Term {
    pub set: Terms,
    pub pass: Pass,
    /// The pass's name: its WGSL function's file stem, its CPU function's name.
    pub name: &'static str,
    pub files: &'static [&'static str],
    pub call: &'static str,
    pub reads: &'static [Buffer],
}

/// The force terms ([`Term`]): gravity, attractors, drag, springs, interaction, then the
/// plane contact, which acts on the sum of the others.
pub const TERMS: [Term; 6] = [
    Term {
        set: Terms::GRAVITY,
        pass: Pass::AccumulateGravity,
        name: "accumulate_gravity",
        files: &["accumulate_gravity"],
        call: "gravity_force(p, f)",
        reads: &[],
    },
    Term {
        set: Terms::ATTRACTORS,
        pass: Pass::AccumulateAttractors,
        name: "accumulate_attractors",
        files: &["accumulate_attractors"],
        call: "attractor_force(p, f)",
        reads: &[Buffer::Attractors],
    },
    Term {
        set: Terms::DRAG,
        pass: Pass::AccumulateDrag,
        name: "accumulate_drag",
        files: &["accumulate_drag"],
        call: "drag_force(p, f)",
        reads: &[],
    },
    Term {
        set: Terms::SPRINGS,
        pass: Pass::AccumulateSprings,
        name: "accumulate_springs",
        files: &["accumulate_springs"],
        call: "spring_force(i, p, f)",
        reads: &[Buffer::SpringOffsets, Buffer::SpringEntries],
    },
    Term {
        set: Terms::INTERACTION,
        pass: Pass::AccumulateInteraction,
        name: "accumulate_interaction",
        files: &["grid_cells", "accumulate_interaction"],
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
        set: Terms::CONTACT,
        pass: Pass::ApplyPlaneContact,
        name: "apply_plane_contact",
        // With the files of the scene's planes (`engine::gpu::kernels`, by `Fixed`).
        files: &["apply_plane_contact"],
        call: "contact_force(p, f)",
        reads: &[Buffer::Planes],
    },
];

impl Term {
    /// The row of a force pass.
    pub fn of(pass: Pass) -> Option<&'static Term> {
        TERMS.iter().find(|t| t.pass == pass)
    }

    /// The buffers its pass binds, in binding order.
    pub fn buffers(&self) -> Vec<Buffer> {
        let mut out = vec![Buffer::Params, Buffer::Particles, Buffer::Forces];
        out.extend_from_slice(self.reads);
        out.sort();
        out
    }
}

/// One generated kernel doing several passes of a stage in one sweep over the particles: the
/// stage's force terms (summed in a register, from zero), the stage's update, and after the last
/// stage of a sub-step the collision response and after the last of a step the finite check.
/// A kernel whose terms read other particles (springs) reads the stage's input from
/// `particles` and writes `particles_out`, so no particle sees a neighbour's updated state; one
/// without such terms updates in place. With no stage (`implicit_euler`) it writes the forces
/// for the solve.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Fused {
    pub terms: Terms,
    pub stage: Option<Stage>,
    pub resolve: bool,
    pub check: bool,
    /// The force starts from the one stored in `base` (verlet's kick-drift), not from zero.
    pub load: bool,
    /// The force of the additive terms (before the plane contact) is stored into `base` for
    /// the next step (verlet's kick, and its prologue).
    pub store: bool,
}

impl Fused {
    /// Reads the stage's input from `particles` and writes `particles_out`.
    pub fn ping_pong(self) -> bool {
        self.stage.is_some() && self.terms.0 & Terms::READS_OTHERS.0 != 0
    }

    /// `fused_<stage>[_resolve][_check]`, or `fused_forces[_store]`.
    pub fn entry_point(self) -> String {
        let mut name = match self.stage {
            Some(s) => format!("fused_{}", s.entry_point().trim_start_matches("integrate_")),
            None if self.store => "fused_forces_store".into(),
            None => "fused_forces".into(),
        };
        if self.resolve {
            name.push_str("_resolve");
        }
        if self.check {
            name.push_str("_check");
        }
        name
    }

    /// The passes it does, in order.
    pub fn passes(self) -> Vec<Pass> {
        let mut out = Vec::new();
        if self.load {
            out.push(Pass::LoadForces);
        } else if self
            .stage
            .is_none_or(|s| s.integrator != Integrator::ImplicitEuler)
        {
            out.push(Pass::ClearForces);
        }
        for p in self.terms.passes() {
            if self.store && p == Pass::ApplyPlaneContact {
                out.push(Pass::StoreForces);
            }
            out.push(p);
        }
        if self.store && !self.terms.contains(Terms::CONTACT) {
            out.push(Pass::StoreForces);
        }
        if let Some(s) = self.stage {
            out.push(Pass::Integrate(s));
        }
        if self.resolve {
            out.push(Pass::ResolvePlaneCollisions);
        }
        if self.check {
            out.push(Pass::CheckFinite);
        }
        out
    }

    pub(super) fn buffers(self) -> Vec<Buffer> {
        use Buffer::*;
        let mut out = vec![Params, Particles];
        for p in self.passes() {
            for b in p.buffers() {
                if !out.contains(&b) && b != Forces {
                    out.push(b);
                }
            }
        }
        if self.stage.is_none() && !self.store {
            out.push(Forces);
        }
        if self.ping_pong() {
            out.push(ParticlesOut);
        }
        out.sort();
        out
    }
}

/// Passes grouped into [`Fused`] kernels: each stage's force terms and update in one, the
/// collision response and the finite check joining the stage that precedes them;
/// `SolveImplicit` (or `SolveDescent`) stays between its stage's forces and update; forces with no stage after
/// them (verlet's prologue) become one forces kernel.
pub(super) fn fuse(passes: &[Pass]) -> Vec<Pass> {
    let mut out = Vec::with_capacity(passes.len());
    let mut terms = Terms::default();
    let (mut load, mut store, mut open) = (false, false, false);
    let kernel = |terms, stage, load, store| {
        Pass::Fused(Fused {
            terms,
            stage,
            resolve: false,
            check: false,
            load,
            store,
        })
    };
    for p in passes {
        match *p {
            Pass::ClearForces | Pass::LoadForces => {
                terms = Terms::default();
                load = *p == Pass::LoadForces;
                store = false;
                open = true;
            }
            Pass::StoreForces => store = true,
            Pass::SolveImplicit | Pass::SolveNewton | Pass::SolveDescent => {
                out.push(kernel(terms, None, load, store));
                out.push(*p);
                terms = Terms::default();
                (load, store, open) = (false, false, false);
            }
            Pass::Integrate(stage) => {
                out.push(kernel(terms, Some(stage), load, store));
                terms = Terms::default();
                (load, store, open) = (false, false, false);
            }
            Pass::ResolvePlaneCollisions | Pass::CheckFinite => match out.last_mut() {
                Some(Pass::Fused(f)) if f.stage.is_some() => {
                    if *p == Pass::CheckFinite {
                        f.check = true;
                    } else {
                        f.resolve = true;
                    }
                }
                _ => out.push(*p),
            },
            other => match Terms::of(other) {
                Some(t) => terms = terms.with(t),
                None => out.push(other),
            },
        }
    }
    if open {
        out.push(kernel(terms, None, load, store));
    }
    out
}
