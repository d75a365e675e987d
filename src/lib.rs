//! polyrsa: saturated random sequential adsorption (RSA) packings of polydisks, after the GPU
//! design of J. Wida's thesis (docs/DESIGN.md). The CLI (src/main.rs) and the tests use this API.

/// Prints a line to stdout. A closed stdout (`polyrsa check DIR | head -1`) is not an error
/// and must never panic: the output files are what matters, and they are written anyway.
#[macro_export]
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), $($arg)*);
    }};
}

/// Prints a line to stderr, ignoring a closed stderr (see [`say!`]).
#[macro_export]
macro_rules! tell {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($arg)*);
    }};
}

/// With $POLYRSA_TRACE set, writes "trace <ms since the first call> <what>" to stderr: where a
/// run's wall clock goes outside its own total_time (the CUDA context, the module load, the files).
pub fn trace(what: &str) {
    static ON: std::sync::OnceLock<Option<std::time::Instant>> = std::sync::OnceLock::new();
    if let Some(start) =
        ON.get_or_init(|| std::env::var_os("POLYRSA_TRACE").map(|_| std::time::Instant::now()))
    {
        tell!("trace {:.1} ms {what}", 1e3 * start.elapsed().as_secs_f64());
    }
}

pub mod analyze;
pub mod backend;
pub mod bench;
pub mod check;
pub mod cli;
pub mod config;
pub mod engine;
pub mod error;
pub mod grid;
pub mod kernel;
pub mod memory;
pub mod merge;
pub mod pictures;
pub mod pipeline;
pub mod results;
pub mod series;
pub mod shape;
pub mod state;

pub use backend::{Backend, BackendKind, Figure, Voxel};
pub use engine::{resume, run, Config, Outcome, StopReason};
pub use error::{Error, Result};
pub use shape::{Disk, Shape};
