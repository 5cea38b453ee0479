//! The reference passes: the seed's model written to be read, one function per pass, each in
//! the same order of operations as its WGSL twin in `shaders/**/<name>.wgsl`, over the same
//! `layout` structs. Generic over the float type: in f32 they round as the shaders do, in f64
//! they are the accuracy reference of the same physics. The files mirror `shaders/` by
//! name: [`terms`] is `shaders/terms/`, [`collide`] `shaders/collide/`, [`integrate`](mod@integrate)
//! `shaders/integrators/integrate.wgsl`; the finite check is here, as
//! `shaders/check_finite.wgsl` is at the top. The fast twin of these functions is
//! [`super::fused`].

// The per-particle functions take what their WGSL twins take, argument for argument.
#![allow(clippy::too_many_arguments)]

pub mod collide;
pub mod integrate;
pub mod terms;

pub use collide::*;
pub use integrate::*;
pub use terms::*;

use crate::layout::Particle;
use crate::real::{Real, V3};

/// A force as the buffer holds it (`vec4`, w unused).
pub type Force<T> = [T; 4];

pub(crate) fn v3<T: Real>(a: [T; 3]) -> V3<T> {
    V3::from_array(a)
}

pub(crate) fn force<T: Real>(f: &Force<T>) -> V3<T> {
    V3::new(f[0], f[1], f[2])
}

pub(crate) fn set_force<T: Real>(f: &mut Force<T>, v: V3<T>) {
    *f = [v.x, v.y, v.z, T::ZERO];
}

/// The lowest id whose position or velocity is not finite (by the exponent bits, as the
/// shader tests them).
pub fn check_finite<T: Real>(particles: &[Particle<T>]) -> Option<u32> {
    particles
        .iter()
        .position(|p| {
            p.position
                .iter()
                .chain(&p.velocity)
                .any(|c| c.is_non_finite())
        })
        .map(|i| i as u32)
}
