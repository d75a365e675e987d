//! An on-disk cache of the NVRTC output, so that a second run does not spend its start-up
//! compiling kernels/stages.cu again. Pure Rust and not behind the `cuda` feature: the CPU-only
//! build and its tests cover every path of it.
//!
//! One file per key, `kernels-<key hash>.ptx`, where the key is whatever decides the PTX (the
//! kernel source, the NVRTC options, the GPU architecture, the NVRTC and crate versions). A
//! file is trusted only when it is exactly what this module would write for that key and its
//! PTX; anything else (another key, a torn or hand-edited file, a stray file under the name)
//! is compiled again and overwritten. Layout:
//! ```text
//! "polyrsa ptx cache v1\n"
//! "key-fnv1a64 <16 hex digits>\n"   FNV-1a 64 of the encoded key (also in the file name)
//! "key-length <decimal>\n"          bytes of the encoded key
//! <encoded key>                     each part as "<byte length>:<part>\n"
//! "ptx-length <decimal>\n"          bytes of the PTX
//! "ptx-fnv1a64 <16 hex digits>\n"   FNV-1a 64 of the PTX
//! <PTX>                             UTF-8, up to the end of the file
//! ```
//! The whole encoded key is stored and compared byte for byte, so two keys whose hashes (and
//! so file names) collide can never be served each other's PTX: the loser is just rebuilt.
//! The length prefix of each part keeps ["ab", "c"] and ["a", "bc"] apart.

use std::ffi::OsString;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use crate::error::Result;

/// Bumped whenever the layout changes: an old entry then reads as damaged and is rebuilt.
const MAGIC: &str = "polyrsa ptx cache v1\n";

/// Larger files are not entries (the PTX of stages.cu is well under a megabyte). Reading is
/// bounded by this so that a huge stray file under an entry's name cannot exhaust memory.
const MAX_ENTRY_BYTES: u64 = 256 << 20;

/// How a call of [`cached_ptx`] got its PTX.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CacheOutcome {
    /// A sound entry for exactly this key was read; nothing was compiled.
    Hit,
    /// No entry: compiled and stored.
    Miss,
    /// An entry was present but damaged or for another key: compiled and stored over it.
    Rebuilt,
    /// No cache folder, or it could not be created or written: compiled, not stored.
    Uncached,
}

/// Where compiled kernels are kept: $POLYRSA_CACHE_DIR if set (empty = caching off), else
/// $XDG_CACHE_HOME/polyrsa, else $HOME/.cache/polyrsa; None if none of these is known.
///
/// An empty or relative $XDG_CACHE_HOME is ignored, as the XDG base directory specification
/// asks (a relative one would scatter caches over whatever folder a run starts in).
pub fn default_dir() -> Option<PathBuf> {
    dir_from(|name| std::env::var_os(name))
}

fn dir_from(var: impl Fn(&str) -> Option<OsString>) -> Option<PathBuf> {
    if let Some(dir) = var("POLYRSA_CACHE_DIR") {
        return (!dir.is_empty()).then(|| PathBuf::from(dir));
    }
    if let Some(xdg) = var("XDG_CACHE_HOME")
        .map(PathBuf::from)
        .filter(|p| p.is_absolute())
    {
        return Some(xdg.join("polyrsa"));
    }
    var("HOME")
        .filter(|home| !home.is_empty())
        .map(|home| PathBuf::from(home).join(".cache").join("polyrsa"))
}

/// The PTX for `key_parts` (e.g. [kernel source, options joined, arch, NVRTC version, crate
/// version]): read from `dir` when a sound entry for exactly this key exists, otherwise
/// `compile()` is called and its output stored atomically (temporary file, fsync, rename). A
/// damaged entry (wrong magic, wrong stored key, truncated, checksum mismatch, not UTF-8) is
/// never trusted: it is rebuilt and overwritten. Failure to create or write the cache is never
/// an error: the compiled PTX is returned with [`CacheOutcome::Uncached`] (the caller may print
/// a warning). Errors from `compile()` are returned as they are, and nothing is stored.
pub fn cached_ptx(
    dir: Option<&Path>,
    key_parts: &[&str],
    compile: impl FnOnce() -> Result<String>,
) -> Result<(String, CacheOutcome)> {
    // An empty path would put entries in the current folder: treat it as caching off.
    let Some(dir) = dir.filter(|d| !d.as_os_str().is_empty()) else {
        return Ok((compile()?, CacheOutcome::Uncached));
    };
    let key = encode_key(key_parts);
    let key_hash = fnv(&key);
    let path = dir.join(format!("kernels-{key_hash:016x}.ptx"));
    let found = read_entry(&path, &key, key_hash);
    if let Found::Sound(ptx) = found {
        return Ok((ptx, CacheOutcome::Hit));
    }
    let ptx = compile()?;
    let entry = encode_entry(&key, key_hash, ptx.as_bytes());
    // An entry too large to be read back would be rebuilt on every run: do not store it.
    let stored = entry.len() as u64 <= MAX_ENTRY_BYTES && store(dir, &path, &entry).is_ok();
    let outcome = match (stored, found) {
        (false, _) => CacheOutcome::Uncached,
        (true, Found::Absent) => CacheOutcome::Miss,
        (true, _) => CacheOutcome::Rebuilt,
    };
    Ok((ptx, outcome))
}

fn fnv(bytes: &[u8]) -> u64 {
    let mut hash = Fnv::new();
    hash.update(bytes);
    hash.0
}

/// Each part as "<byte length>:<part>\n": a prefix code, so distinct part lists never encode
/// alike (joining with a separator would confuse parts that contain the separator).
fn encode_key(parts: &[&str]) -> Vec<u8> {
    let mut key = Vec::with_capacity(parts.iter().map(|p| p.len() + 24).sum());
    for part in parts {
        key.extend_from_slice(format!("{}:", part.len()).as_bytes());
        key.extend_from_slice(part.as_bytes());
        key.push(b'\n');
    }
    key
}

/// The start of every entry for this key, up to and including the encoded key.
fn entry_prefix(key: &[u8], key_hash: u64) -> Vec<u8> {
    let mut bytes = Vec::with_capacity(key.len() + 80);
    bytes.extend_from_slice(MAGIC.as_bytes());
    bytes.extend_from_slice(
        format!("key-fnv1a64 {key_hash:016x}\nkey-length {}\n", key.len()).as_bytes(),
    );
    bytes.extend_from_slice(key);
    bytes
}

/// The one encoding of an entry: written by `store`, and rebuilt from a file's PTX to check
/// that file byte for byte (so no header field can be wrong, padded or re-cased unnoticed).
fn encode_entry(key: &[u8], key_hash: u64, ptx: &[u8]) -> Vec<u8> {
    let mut bytes = entry_prefix(key, key_hash);
    bytes.reserve(ptx.len() + 64);
    bytes.extend_from_slice(
        format!("ptx-length {}\nptx-fnv1a64 {:016x}\n", ptx.len(), fnv(ptx)).as_bytes(),
    );
    bytes.extend_from_slice(ptx);
    bytes
}

/// The PTX of `bytes` if they are exactly the entry for this key and that PTX.
fn decode_entry(bytes: &[u8], key: &[u8], key_hash: u64) -> Option<String> {
    let rest = bytes.strip_prefix(entry_prefix(key, key_hash).as_slice())?;
    let line = rest.split(|&b| b == b'\n').next()?;
    let length: usize = std::str::from_utf8(line)
        .ok()?
        .strip_prefix("ptx-length ")?
        .parse()
        .ok()?;
    let ptx = &rest[rest.len().checked_sub(length)?..];
    if encode_entry(key, key_hash, ptx) != bytes {
        return None;
    }
    String::from_utf8(ptx.to_vec()).ok()
}

enum Found {
    Absent,
    Sound(String),
    /// Present but not a sound entry for this key (or unreadable).
    Damaged,
}

fn read_entry(path: &Path, key: &[u8], key_hash: u64) -> Found {
    match std::fs::metadata(path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Found::Absent,
        // Only a regular file is opened: opening a named pipe would block the run.
        Ok(meta) if meta.is_file() => {}
        _ => return Found::Damaged,
    }
    let Ok(file) = std::fs::File::open(path) else {
        return Found::Damaged;
    };
    let mut bytes = Vec::new();
    if file
        .take(MAX_ENTRY_BYTES + 1)
        .read_to_end(&mut bytes)
        .is_err()
        || bytes.len() as u64 > MAX_ENTRY_BYTES
    {
        return Found::Damaged;
    }
    decode_entry(&bytes, key, key_hash).map_or(Found::Damaged, Found::Sound)
}

/// Writes `bytes` to `path` through a temporary file in `dir`, flushed to the disk, then
/// renamed: a reader sees the old entry or the new one, never a partial one. Not
/// results::write_atomic: its temporary is named by the process id alone, so two threads of
/// one process (test threads, say) storing the same key would write one temporary at once;
/// here a counter makes each temporary unique. The folder is not fsynced after the rename: a
/// lost entry is only a miss next time.
fn store(dir: &Path, path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    static WRITES: AtomicU64 = AtomicU64::new(0);
    std::fs::create_dir_all(dir)?;
    let mut temporary = path.as_os_str().to_owned();
    temporary.push(format!(
        ".tmp{}-{}",
        std::process::id(),
        WRITES.fetch_add(1, Ordering::Relaxed)
    ));
    let temporary = PathBuf::from(temporary);
    let written = (|| {
        let mut file = std::fs::File::create(&temporary)?;
        file.write_all(bytes)?;
        file.sync_all()?;
        std::fs::rename(&temporary, path)
    })();
    if written.is_err() {
        let _ = std::fs::remove_file(&temporary);
    }
    written
}

/// FNV-1a 64: enough to catch a damaged or hand-edited file (this is not security). The kernel
/// cache's key and checksum hash, and the checksum of format-2 state files (src/state.rs); `.0` is the hash so far.
pub(crate) struct Fnv(pub(crate) u64);

impl Fnv {
    pub(crate) fn new() -> Self {
        Fnv(0xcbf2_9ce4_8422_2325)
    }
    pub(crate) fn update(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0 ^ b as u64).wrapping_mul(0x0100_0000_01b3);
        }
    }
}
