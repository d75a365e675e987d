//! The lock of a run's output folder: one `run` (fresh or `--resume`) at a time writes into it.
//! The lock is an OS file lock (flock, through std's `File::try_lock`) on the folder itself,
//! which dies with its process however that ends, SIGKILL included: a killed run's lock never
//! blocks the folder, and no lock file is left behind. The run refused is told who holds the
//! lock from /proc/locks (its pid) and /proc/PID/cmdline (its command), where they exist.
//! A file system without flock (some NFS or Lustre mounts) gets a warning, not a refusal.

use std::path::Path;

use crate::error::{Error, Result};

/// An output folder locked for this process, until dropped.
#[derive(Debug)]
pub struct FolderLock {
    _folder: Option<std::fs::File>,
}

/// Locks the existing folder `dir` (`flag`, e.g. `--out`, names it in messages). Another
/// process holding it is bad input naming that process.
pub fn lock(dir: &Path, flag: &str) -> Result<FolderLock> {
    let folder = std::fs::File::open(dir)
        .map_err(|e| Error::Input(format!("{flag} {}: {e}", dir.display())))?;
    match folder.try_lock() {
        Ok(()) => Ok(FolderLock {
            _folder: Some(folder),
        }),
        Err(std::fs::TryLockError::WouldBlock) => {
            let who = match holder(dir) {
                Some(holder) => format!("another polyrsa run ({holder})"),
                None => "another polyrsa run".to_string(),
            };
            Err(Error::Input(format!(
                "{flag} {}: in use by {who}; wait for it to end, or use another folder",
                dir.display()
            )))
        }
        Err(std::fs::TryLockError::Error(e)) => {
            tell!(
                "warning: {flag} {}: cannot lock the folder ({e}); a second run into it at the \
                 same time would not be stopped",
                dir.display()
            );
            Ok(FolderLock { _folder: None })
        }
    }
}

/// "pid N: COMMAND" of the process holding the flock on `dir`, from /proc/locks (Linux).
fn holder(dir: &Path) -> Option<String> {
    use std::os::unix::fs::MetadataExt;
    let inode = std::fs::metadata(dir).ok()?.ino();
    let locks = std::fs::read_to_string("/proc/locks").ok()?;
    // "1: FLOCK  ADVISORY  WRITE 12345 00:2d:67890 0 EOF": the pid, then MAJOR:MINOR:INODE
    let pid = locks.lines().find_map(|line| {
        let fields: Vec<&str> = line.split_whitespace().collect();
        let at = fields.iter().position(|f| *f == "FLOCK")?;
        let pid = fields.get(at + 3)?;
        let file = fields.get(at + 4)?;
        let file_inode: u64 = file.rsplit(':').next()?.parse().ok()?;
        (file_inode == inode).then(|| pid.to_string())
    })?;
    let command = std::fs::read(format!("/proc/{pid}/cmdline"))
        .map(|bytes| {
            String::from_utf8_lossy(&bytes)
                .split('\0')
                .filter(|a| !a.is_empty())
                .collect::<Vec<_>>()
                .join(" ")
        })
        .unwrap_or_default();
    Some(match command.is_empty() {
        true => format!("pid {pid}"),
        false => format!("pid {pid}: {command}"),
    })
}
