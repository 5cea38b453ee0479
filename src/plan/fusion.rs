//! The integrator stages ([`Stage`]) and the kernel that does a stage's force terms, update,
//! response and check in one sweep ([`Fused`]). Which passes a fused kernel does, and
//! `fuse`, which groups a plan's passes into them, are in `plan::pass`.

use super::term::Terms;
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
        self.stage.is_some() && self.terms.bits() & Terms::READS_OTHERS.bits() != 0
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
}
