//! What motes measures about a run: CPU-vs-GPU parity (and, as they land, accuracy and
//! stability studies).

pub mod parity;
