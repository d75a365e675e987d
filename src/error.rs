//! Errors are values; main maps each kind to an exit code (DESIGN.md, Contracts).

use crate::shape::ShapeError;

#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// Bad input or usage: the message names the flag, file or line. Exit code 2.
    #[error("{0}")]
    Input(String),
    #[error(transparent)]
    Shape(#[from] ShapeError),
    /// A failure while running (GPU, a write that fails mid-run). Exit code 3.
    #[error("{0}")]
    Runtime(String),
}

impl Error {
    pub fn exit_code(&self) -> i32 {
        match self {
            Error::Input(_) | Error::Shape(_) => 2,
            Error::Runtime(_) => 3,
        }
    }
}

pub type Result<T> = std::result::Result<T, Error>;
