//! How many times this thread has built each table derived from a scene's spring graph: the
//! CSR rows, the multigrid hierarchy and the colouring. Each is built once per engine
//! construction, in the lowering stage (`plan::lower`), and both engines read that one copy;
//! `tests/lowering.rs` counts the builds to show it. A per-thread count, so that tests running
//! side by side do not see each other's builds.

use std::cell::Cell;

/// The builds of each table so far on this thread.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Builds {
    /// The spring graph's CSR rows (`plan::Springs::of`).
    pub csr: u64,
    /// The multigrid hierarchy (`multigrid::Hierarchy::build`).
    pub hierarchy: u64,
    /// `block_descent`'s colouring (`colour::Colouring::greedy`).
    pub colouring: u64,
}

impl std::ops::Sub for Builds {
    type Output = Builds;
    fn sub(self, before: Builds) -> Builds {
        Builds {
            csr: self.csr - before.csr,
            hierarchy: self.hierarchy - before.hierarchy,
            colouring: self.colouring - before.colouring,
        }
    }
}

thread_local! {
    static BUILDS: Cell<Builds> = const {
        Cell::new(Builds {
            csr: 0,
            hierarchy: 0,
            colouring: 0,
        })
    };
}

/// This thread's builds so far.
pub fn builds() -> Builds {
    BUILDS.with(Cell::get)
}

/// Counts one build (called by each table's builder).
pub(crate) fn count(f: impl FnOnce(&mut Builds)) {
    BUILDS.with(|b| {
        let mut v = b.get();
        f(&mut v);
        b.set(v);
    });
}
