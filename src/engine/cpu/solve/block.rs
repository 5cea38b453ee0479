//! Symmetric 3 x 3 blocks, for CG's block-Jacobi preconditioner, the multigrid's smoother and
//! block descent's Newton steps: the twin of `shaders/solve/block.wgsl`, operation for
//! operation.

use crate::real::{Real, V3};

/// A symmetric 3 x 3 block: xx, yy, zz, xy, xz, yz.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Block<T: Real> {
    pub d: V3<T>,
    pub o: V3<T>,
}

impl<T: Real> Block<T> {
    /// s I.
    pub fn scalar(s: T) -> Self {
        Block {
            d: V3::splat(s),
            o: V3::zero(),
        }
    }
    /// self += a n n^T + c I (`add_spring` in WGSL).
    pub fn add_spring(&mut self, n: V3<T>, a: T, c: T) {
        self.d += (a * n).mul_elem(n) + V3::splat(c);
        self.o += a * V3::new(n.x * n.y, n.x * n.z, n.y * n.z);
    }
    /// self += other.
    pub fn add(&mut self, other: Block<T>) {
        self.d += other.d;
        self.o += other.o;
    }
    /// The adjugate and determinant: inverse = adjugate / det (`block_inverse` in WGSL).
    pub fn adjugate(self) -> (Block<T>, T) {
        let (xx, yy, zz) = (self.d.x, self.d.y, self.d.z);
        let (xy, xz, yz) = (self.o.x, self.o.y, self.o.z);
        let a00 = yy * zz - yz * yz;
        let a11 = xx * zz - xz * xz;
        let a22 = xx * yy - xy * xy;
        let a01 = xz * yz - xy * zz;
        let a02 = xy * yz - xz * yy;
        let a12 = xy * xz - xx * yz;
        let det = xx * a00 + xy * a01 + xz * a02;
        (
            Block {
                d: V3::new(a00, a11, a22),
                o: V3::new(a01, a02, a12),
            },
            det,
        )
    }
    /// The inverse (zero where the block is singular).
    pub fn inverse(self) -> Block<T> {
        let (adj, det) = self.adjugate();
        if det > T::ZERO {
            let inv = T::ONE / det;
            Block {
                d: inv * adj.d,
                o: inv * adj.o,
            }
        } else {
            Block::default()
        }
    }
    /// self r.
    pub fn apply(self, r: V3<T>) -> V3<T> {
        V3::new(
            self.d.x * r.x + self.o.x * r.y + self.o.y * r.z,
            self.o.x * r.x + self.d.y * r.y + self.o.z * r.z,
            self.o.y * r.x + self.o.z * r.y + self.d.z * r.z,
        )
    }
}
