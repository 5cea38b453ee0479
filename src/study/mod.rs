//! What motes measures about a run: CPU-vs-GPU parity ([`parity`]) and stability ([`stability`]:
//! the advisor's predicted time-step limits, and blow-up time steps measured by bisection), and
//! the figures that show them ([`figure`]).

pub mod accuracy;
pub mod figure;
pub mod parity;
pub mod stability;
