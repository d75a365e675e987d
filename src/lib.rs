//! polyrsa: saturated random sequential adsorption (RSA) packings of polydisks, after the GPU
//! design of J. Wida's thesis (docs/DESIGN.md). The CLI (src/main.rs) and the tests use this API.

/// Prints a line to stdout. A closed stdout (`polyrsa check DIR | head -1`: EPIPE) is not an
/// error and must never panic: the output files are what matters, and they are written anyway.
/// Any other failure (stdout redirected to a full disk: ENOSPC, EFBIG) is kept by
/// [`note_stdout`]: the command's files are still written, and main ends with exit 3 and says
/// so ([`stdout_error`]), since a cut report must not pass for a whole one.
#[macro_export]
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        $crate::note_stdout(writeln!(std::io::stdout(), $($arg)*));
    }};
}

/// The first failure writing stdout other than a closed pipe (see [`say!`]).
static STDOUT_ERROR: std::sync::OnceLock<String> = std::sync::OnceLock::new();

/// Keeps the first error of a write to stdout, except a closed pipe (EPIPE), which is the
/// reader's choice (`| head -1`) and stays silent.
pub fn note_stdout(written: std::io::Result<()>) {
    if let Err(error) = written {
        if error.kind() != std::io::ErrorKind::BrokenPipe {
            let _ = STDOUT_ERROR.set(error.to_string());
        }
    }
}

/// Flushes stdout and returns the first failure writing it (a closed pipe excepted), if any:
/// main turns it into exit 3 with a message on stderr.
pub fn stdout_error() -> Option<String> {
    use std::io::Write as _;
    note_stdout(std::io::stdout().flush());
    STDOUT_ERROR.get().cloned()
}

/// Ignores SIGXFSZ (a file past `ulimit -f`), whose default action ends the process at once
/// with no message: ignored, the write fails with EFBIG instead, and the error path names the
/// file and exits 3 as for a full disk, earlier files kept.
pub fn ignore_file_size_signal() {
    #[cfg(unix)]
    // SAFETY: installing SIG_IGN for one signal has no handler code to be unsafe in; it is done
    // once at the start of main, before any thread is started.
    unsafe {
        libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
    }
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
pub mod formats;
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
pub use config::Boundary;
pub use engine::{resume, run, Config, Outcome, StopReason};
pub use error::{Error, Result};
pub use shape::{Disk, Shape};
