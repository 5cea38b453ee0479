//! The float type the CPU engine computes in. `f32` is the engines' type, the one the GPU
//! uses; `f64` runs the same physics code as an accuracy reference (`motes accuracy`). Only
//! what the passes need is here: the field operations, `sqrt`, and the constants, plus a
//! small three-vector whose operations are spelled in the same order as WGSL's (a dot product
//! is `x*x + y*y + z*z`, left to right), so that the `f32` CPU engine and the shaders round
//! alike.

use std::fmt::Debug;
use std::ops::{Add, AddAssign, Div, Mul, MulAssign, Neg, Sub, SubAssign};

/// A floating-point type the CPU engine can run in (`f32` or `f64`).
pub trait Real:
    Copy
    + Default
    + Debug
    + PartialEq
    + PartialOrd
    + Send
    + Sync
    + 'static
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign
    + Mul<V3<Self>, Output = V3<Self>>
{
    const ZERO: Self;
    const ONE: Self;
    /// The machine epsilon (the gap between 1 and the next number).
    const EPSILON: Self;
    const INFINITY: Self;
    /// `"f32"` or `"f64"`.
    const NAME: &'static str;
    fn from_f32(v: f32) -> Self;
    fn from_f64(v: f64) -> Self;
    fn from_u32(v: u32) -> Self;
    fn to_f32(self) -> f32;
    fn to_f64(self) -> f64;
    fn sqrt(self) -> Self;
    fn abs(self) -> Self;
    fn min(self, other: Self) -> Self;
    fn max(self, other: Self) -> Self;
    /// NaN or infinite, by the exponent bits (as the shaders test it).
    fn is_non_finite(self) -> bool;
    /// The number's bits, widened to 64 (equal exactly when the numbers are the same bits).
    fn bits(self) -> u64;
}

macro_rules! real {
    ($t:ty, $name:literal, $exp_mask:expr, $bits:ty) => {
        impl Real for $t {
            const ZERO: Self = 0.0;
            const ONE: Self = 1.0;
            const EPSILON: Self = <$t>::EPSILON;
            const INFINITY: Self = <$t>::INFINITY;
            const NAME: &'static str = $name;
            fn from_f32(v: f32) -> Self {
                v as $t
            }
            fn from_f64(v: f64) -> Self {
                v as $t
            }
            fn from_u32(v: u32) -> Self {
                v as $t
            }
            fn to_f32(self) -> f32 {
                self as f32
            }
            fn to_f64(self) -> f64 {
                self as f64
            }
            fn sqrt(self) -> Self {
                <$t>::sqrt(self)
            }
            fn abs(self) -> Self {
                <$t>::abs(self)
            }
            fn min(self, other: Self) -> Self {
                <$t>::min(self, other)
            }
            fn max(self, other: Self) -> Self {
                <$t>::max(self, other)
            }
            fn is_non_finite(self) -> bool {
                let mask: $bits = $exp_mask;
                self.to_bits() & mask == mask
            }
            fn bits(self) -> u64 {
                self.to_bits() as u64
            }
        }

        impl Mul<V3<$t>> for $t {
            type Output = V3<$t>;
            fn mul(self, v: V3<$t>) -> V3<$t> {
                V3::new(self * v.x, self * v.y, self * v.z)
            }
        }
    };
}

real!(f32, "f32", 0x7f80_0000u32, u32);
real!(f64, "f64", 0x7ff0_0000_0000_0000u64, u64);

/// A three-vector of `T`; componentwise arithmetic, WGSL's operation order.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct V3<T> {
    pub x: T,
    pub y: T,
    pub z: T,
}

impl<T: Real> V3<T> {
    pub const fn new(x: T, y: T, z: T) -> Self {
        V3 { x, y, z }
    }
    pub fn zero() -> Self {
        V3::new(T::ZERO, T::ZERO, T::ZERO)
    }
    pub fn from_array(a: [T; 3]) -> Self {
        V3::new(a[0], a[1], a[2])
    }
    pub fn to_array(self) -> [T; 3] {
        [self.x, self.y, self.z]
    }
    /// `x*x + y*y + z*z`, left to right.
    pub fn dot(self, o: Self) -> T {
        self.x * o.x + self.y * o.y + self.z * o.z
    }
    pub fn length(self) -> T {
        self.dot(self).sqrt()
    }
    /// |x| + |y| + |z|.
    pub fn abs_sum(self) -> T {
        self.x.abs() + self.y.abs() + self.z.abs()
    }
    pub fn splat(v: T) -> Self {
        V3::new(v, v, v)
    }
    /// Componentwise product.
    pub fn mul_elem(self, o: Self) -> Self {
        V3::new(self.x * o.x, self.y * o.y, self.z * o.z)
    }
    pub fn cross(self, o: Self) -> Self {
        V3::new(
            self.y * o.z - self.z * o.y,
            self.z * o.x - self.x * o.z,
            self.x * o.y - self.y * o.x,
        )
    }
    pub fn is_non_finite(self) -> bool {
        self.x.is_non_finite() || self.y.is_non_finite() || self.z.is_non_finite()
    }
    /// Converts each component (exact from f32 to f64; rounded the other way).
    pub fn cast<U: Real>(self) -> V3<U> {
        V3::new(
            U::from_f64(self.x.to_f64()),
            U::from_f64(self.y.to_f64()),
            U::from_f64(self.z.to_f64()),
        )
    }
}

impl<T: Real> Add for V3<T> {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        V3::new(self.x + o.x, self.y + o.y, self.z + o.z)
    }
}

impl<T: Real> Sub for V3<T> {
    type Output = Self;
    fn sub(self, o: Self) -> Self {
        V3::new(self.x - o.x, self.y - o.y, self.z - o.z)
    }
}

impl<T: Real> Neg for V3<T> {
    type Output = Self;
    fn neg(self) -> Self {
        V3::new(-self.x, -self.y, -self.z)
    }
}

impl<T: Real> Mul<T> for V3<T> {
    type Output = Self;
    fn mul(self, s: T) -> Self {
        V3::new(self.x * s, self.y * s, self.z * s)
    }
}

impl<T: Real> Div<T> for V3<T> {
    type Output = Self;
    fn div(self, s: T) -> Self {
        V3::new(self.x / s, self.y / s, self.z / s)
    }
}

impl<T: Real> AddAssign for V3<T> {
    fn add_assign(&mut self, o: Self) {
        *self = *self + o;
    }
}

impl<T: Real> SubAssign for V3<T> {
    fn sub_assign(&mut self, o: Self) {
        *self = *self - o;
    }
}
