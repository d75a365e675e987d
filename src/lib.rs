//! polyrsa: saturated random sequential adsorption (RSA) packings of polydisks, after the GPU
//! design of J. Wida's thesis (docs/DESIGN.md). The CLI (src/main.rs) and the tests use this API.

pub mod backend;
pub mod bench;
pub mod check;
pub mod config;
pub mod engine;
pub mod error;
pub mod grid;
pub mod kernel;
pub mod memory;
pub mod pictures;
pub mod pipeline;
pub mod results;
pub mod shape;
pub mod state;

pub use backend::{Backend, BackendKind, Figure, Voxel};
pub use engine::{resume, run, Config, Outcome, StopReason};
pub use error::{Error, Result};
pub use shape::{Disk, Shape};
