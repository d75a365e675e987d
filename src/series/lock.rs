//! The lock of a run's output folder: one `run` (fresh or `--resume`) at a time writes into it.
//! The lock is an OS file lock (flock, through std's `File::try_lock`) on `OUT/.polyrsa-lock`,
//! which dies with its process however that ends, SIGKILL included: a killed run's lock never
//! blocks the folder. The file itself stays (removing it would let a third run lock a new file
//! while a second still waits on the old one); it holds the pid and command line of the run
//! that holds the lock, for the message of the run refused.

use std::io::{Read, Seek, Write};
use std::path::Path;

use crate::error::{Error, Result};

/// The lock file's name in an output folder.
pub const LOCK_FILE: &str = ".polyrsa-lock";

/// An output folder locked for this process, until dropped.
#[derive(Debug)]
pub struct FolderLock {
    _file: std::fs::File,
}

/// Locks the existing folder `dir` (`flag`, e.g. `--out`, names it in messages). Another
/// polyrsa run holding it is bad input naming that run.
pub fn lock(dir: &Path, flag: &str) -> Result<FolderLock> {
    let path = dir.join(LOCK_FILE);
    let cannot = |e: std::io::Error| {
        Error::Input(format!("{flag} {}: cannot write there: {e}", dir.display()))
    };
    let mut file = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(&path)
        .map_err(cannot)?;
    match file.try_lock() {
        Ok(()) => {}
        Err(std::fs::TryLockError::WouldBlock) => {
            let mut holder = String::new();
            let _ = file.read_to_string(&mut holder);
            let holder = holder.trim();
            let who = match holder.is_empty() {
                true => "another polyrsa run".to_string(),
                false => format!("another polyrsa run ({holder})"),
            };
            return Err(Error::Input(format!(
                "{flag} {}: in use by {who}; wait for it to end, or use another folder",
                dir.display()
            )));
        }
        Err(std::fs::TryLockError::Error(e)) => return Err(cannot(e)),
    }
    // who holds it, for the message of a run refused meanwhile
    let command: Vec<String> = std::env::args().collect();
    let text = format!("pid {}: {}\n", std::process::id(), command.join(" "));
    let written = file
        .set_len(0)
        .and_then(|()| file.rewind())
        .and_then(|()| file.write_all(text.as_bytes()));
    written.map_err(cannot)?;
    Ok(FolderLock { _file: file })
}
