//! Errors are values; main maps each kind to an exit code (DESIGN.md, Contracts): bad input 2,
//! a failure while running 3. A failure that has an underlying error keeps it as its
//! [`std::error::Error::source`] (an I/O error, a driver's or NVRTC's error), so a caller (a
//! Python binding, a test) can tell a full disk from a lost GPU without parsing the message;
//! the message a person reads is the context with the cause appended.

use std::path::Path;

use crate::shape::ShapeError;

/// Any error a library caller may want to keep and inspect: the cause of an [`Error::Device`].
pub type Cause = Box<dyn std::error::Error + Send + Sync + 'static>;

/// Every error of the library. (Display and `source` are written out below rather than
/// derived: a packing's error must give its inner [`Error`] itself as the source, which a
/// caller can downcast, not the `Box` that holds it.)
#[derive(Debug)]
pub enum Error {
    /// Bad input or usage: the message names the flag, file or line. Exit code 2.
    Input(String),
    /// A shape that cannot be packed (the message names the flag or file). Exit code 2.
    Shape(ShapeError),
    /// A file or folder that could not be written, read, renamed or removed while running (a
    /// full disk, a folder gone away). `what` says what was being done, e.g.
    /// `could not write out/results.json`. Exit code 3.
    Io {
        what: String,
        source: std::io::Error,
    },
    /// The GPU's driver or its run-time compiler (NVRTC) failed: a launch, a copy, a lost
    /// device. `what` says what was being done, e.g. `CUDA launch`. Exit code 3.
    Device { what: String, source: Cause },
    /// A picture that could not be drawn (plotters' error, often an I/O one inside). Exit code 3.
    Draw { what: String, source: Cause },
    /// A failure while running that has no underlying error: a broken invariant (a full
    /// neighbour-grid cell), a bench whose runs failed their checks. Exit code 3.
    Failed(String),
    /// A packing of a series failed with `source`; `advice` says where its state is and how
    /// to continue. Shown as `seed SEED: SOURCE` and the advice on the next line. Exit code 3.
    Packing {
        seed: u64,
        source: Box<Error>,
        advice: String,
    },
    /// A launch refused because a stop (an interrupt, `--max-seconds`) was due
    /// ([`crate::kernel::device::Stop`]). The pipelines turn it into an abandoned iteration;
    /// it reaches a caller only from a pipeline's own calls. Exit code 130, as an interrupt.
    Stopped,
}

impl std::fmt::Display for Error {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Error::Input(message) | Error::Failed(message) => f.write_str(message),
            Error::Shape(error) => error.fmt(f),
            Error::Io { what, source } => write!(f, "{what}: {source}"),
            Error::Device { what, source } | Error::Draw { what, source } => {
                write!(f, "{what}: {source}")
            }
            Error::Packing {
                seed,
                source,
                advice,
            } => write!(f, "seed {seed}: {source}\n{advice}"),
            Error::Stopped => f.write_str("stopped (interrupt or time limit) inside an iteration"),
        }
    }
}

impl std::error::Error for Error {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Error::Input(_) | Error::Failed(_) | Error::Stopped => None,
            // (transparent, as before: the shape error's own cause, if any)
            Error::Shape(error) => std::error::Error::source(error),
            Error::Io { source, .. } => Some(source),
            Error::Device { source, .. } | Error::Draw { source, .. } => Some(source.as_ref()),
            Error::Packing { source, .. } => Some(source.as_ref()),
        }
    }
}

impl From<ShapeError> for Error {
    fn from(error: ShapeError) -> Error {
        Error::Shape(error)
    }
}

impl Error {
    pub fn exit_code(&self) -> i32 {
        match self {
            Error::Input(_) | Error::Shape(_) => 2,
            Error::Io { .. }
            | Error::Device { .. }
            | Error::Draw { .. }
            | Error::Failed(_)
            | Error::Packing { .. } => 3,
            Error::Stopped => 130,
        }
    }

    /// A failure while running (exit code 3), as opposed to bad input.
    pub fn is_runtime(&self) -> bool {
        self.exit_code() == 3
    }

    /// A GPU driver or NVRTC failure while doing `what` (e.g. `CUDA launch`), keeping `source`.
    pub fn device(what: impl Into<String>, source: impl Into<Cause>) -> Error {
        Error::Device {
            what: what.into(),
            source: source.into(),
        }
    }

    /// An I/O failure while doing `what` (e.g. `could not remove out/state.bin`).
    pub fn io(what: impl Into<String>, source: std::io::Error) -> Error {
        Error::Io {
            what: what.into(),
            source,
        }
    }

    /// `path` could not be written: `could not write PATH: CAUSE`.
    pub fn write(path: &Path, source: std::io::Error) -> Error {
        Error::io(format!("could not write {}", path.display()), source)
    }

    /// A value that could not be encoded as JSON for `path` (which the caller then writes): an
    /// I/O error of kind InvalidData around serde_json's, as serde_json itself converts it.
    pub fn encode(path: &Path, source: serde_json::Error) -> Error {
        Error::write(path, source.into())
    }
}

pub type Result<T> = std::result::Result<T, Error>;

/// A number for a message a person reads: as Rust writes it where that is short (`-2`, `0.5`,
/// `1e-7`), else to 6 significant digits (`2.00000000000000004` reads `2`, a radius of 10^300
/// written out in 301 digits reads `1e300`), so that no message prints a 300-digit number.
pub fn short_number(x: f64) -> String {
    let plain = x.to_string();
    if plain.len() <= 12 || !x.is_finite() {
        return plain;
    }
    let magnitude = x.abs();
    if (1e-4..1e6).contains(&magnitude) {
        // 6 significant digits in fixed notation, trailing zeros dropped
        let before_point = magnitude.log10().floor() as i32 + 1;
        let decimals = (6 - before_point).max(0) as usize;
        let fixed = format!("{x:.decimals$}");
        return match fixed.contains('.') {
            true => fixed
                .trim_end_matches('0')
                .trim_end_matches('.')
                .to_string(),
            false => fixed,
        };
    }
    let scientific = format!("{x:.5e}");
    match scientific.split_once('e') {
        Some((mantissa, exponent)) if mantissa.contains('.') => {
            let mantissa = mantissa.trim_end_matches('0').trim_end_matches('.');
            format!("{mantissa}e{exponent}")
        }
        _ => scientific,
    }
}

/// Refuses (bad input naming `flag`) a `value` outside `range`: the bounds clap checks on the
/// command line, checked again for a library caller that builds a request itself.
pub fn check_range<T>(flag: &str, value: T, range: std::ops::RangeInclusive<T>) -> Result<()>
where
    T: PartialOrd + std::fmt::Display,
{
    match range.contains(&value) {
        true => Ok(()),
        false => Err(Error::Input(format!(
            "{flag}: {value} is not in {}..={}",
            range.start(),
            range.end()
        ))),
    }
}
