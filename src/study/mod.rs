//! What motes measures about a run: CPU-vs-GPU parity ([`parity`]) and stability ([`stability`]:
//! the advisor's predicted time-step limits, and blow-up time steps measured by bisection), and
//! what accuracy costs ([`accuracy`]); `crate::figure` draws their figures.

pub mod accuracy;
pub mod fluid;
pub mod parity;
pub mod stability;
