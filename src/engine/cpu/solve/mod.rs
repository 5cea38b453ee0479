//! The implicit solves on the CPU, file for file the twins of `shaders/solve/`:
//!
//! | file | twin | what |
//! |---|---|---|
//! | [`implicit_euler`] | `implicit_euler.wgsl` | [`ImplicitSolve`]: backward Euler's CG, a function per kernel |
//! | [`block`] | `block.wgsl` | symmetric 3 x 3 blocks (block Jacobi, the smoother, descent) |
//! | [`multigrid`] | `multigrid.wgsl` | the smoothed-aggregation V-cycle preconditioner |
//! | [`descent`] | `descent_*.wgsl` | block descent (Gauss-Seidel over the colouring) |
//! | [`reduce`] | the reductions of `implicit_euler.wgsl` | dot products in the GPU's order |
//! | [`team`] | (the dispatch sequence) | the threads that run one solve's iterations together |

pub mod block;
pub mod descent;
pub mod implicit_euler;
pub mod multigrid;
pub mod reduce;
pub mod team;

pub use implicit_euler::{ImplicitSolve, SolveOutcome};
