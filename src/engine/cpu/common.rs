//! What every CPU pass shares, as `shaders/common.wgsl` and `shaders/check_finite.wgsl` are
//! what every kernel shares: a force as the buffer holds it, the vector helpers, and the
//! finite check.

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
