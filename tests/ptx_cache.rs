//! The on-disk NVRTC cache (polyrsa::backend::ptx_cache): hits skip the compiler, every other
//! key misses, a damaged entry of any kind is rebuilt and never served, a cache that cannot be
//! written only costs the caching, and compiler errors come through untouched.

mod common;

use std::cell::Cell;
use std::ffi::OsString;
use std::path::{Path, PathBuf};

use polyrsa::backend::ptx_cache::{cached_ptx, default_dir, CacheOutcome};
use polyrsa::Error;

const KEY: [&str; 5] = [
    "extern \"C\" __global__ void k() {}",
    "--fmad=false",
    "compute_90",
    "nvrtc 13.0",
    "polyrsa 0.1.0",
];
const PTX: &str = ".version 8.0\n.target sm_90\n.address_size 64\n// fresh\n";

/// One lookup whose compiler returns `ptx`: (PTX returned, outcome, times compile ran).
fn lookup(dir: Option<&Path>, key: &[&str], ptx: &str) -> (String, CacheOutcome, u32) {
    let calls = Cell::new(0);
    let (got, outcome) = cached_ptx(dir, key, || {
        calls.set(calls.get() + 1);
        Ok(ptx.to_string())
    })
    .expect("a compiler that succeeds gives PTX");
    (got, outcome, calls.get())
}

/// The files in `dir`, sorted.
fn files(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .expect("cache folder")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

/// A cache folder holding one fresh entry for KEY: (folder, entry path).
fn fresh_entry(name: &str) -> (common::Scratch, PathBuf) {
    let dir = common::scratch(name);
    assert_eq!(lookup(Some(&dir), &KEY, PTX).1, CacheOutcome::Miss);
    let names = files(&dir);
    assert_eq!(names.len(), 1, "one entry: {names:?}");
    let path = dir.join(&names[0]);
    (dir, path)
}

/// After `damage` to KEY's entry the next lookup compiles again, returns the new compiler's
/// PTX and overwrites the entry, which is then a hit.
fn assert_rebuilt(dir: &Path, what: &str) {
    let fresh = "// rebuilt\n";
    let (got, outcome, calls) = lookup(Some(dir), &KEY, fresh);
    assert_eq!(outcome, CacheOutcome::Rebuilt, "{what}");
    assert_eq!(calls, 1, "{what}: compiled again");
    assert_eq!(got, fresh, "{what}: the fresh PTX, not the damaged entry's");
    let (got, outcome, calls) = lookup(Some(dir), &KEY, "// never");
    assert_eq!(
        (got.as_str(), outcome, calls),
        (fresh, CacheOutcome::Hit, 0),
        "{what}: the rebuilt entry is sound"
    );
}

/// FNV-1a 64, written out here (not the crate's) to forge entries with a correct checksum.
fn fnv1a64(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

#[test]
fn a_miss_compiles_and_stores_then_a_hit_does_not_compile() {
    // The folder does not exist yet: the cache creates it (a fresh machine has no ~/.cache).
    let root = common::scratch("ptx-hit");
    let dir = root.join("nested").join("cache");
    let (got, outcome, calls) = lookup(Some(&dir), &KEY, PTX);
    assert_eq!((got.as_str(), outcome, calls), (PTX, CacheOutcome::Miss, 1));

    let names = files(&dir);
    assert_eq!(names.len(), 1, "one entry and no temporary left: {names:?}");
    let hash = names[0]
        .strip_prefix("kernels-")
        .and_then(|n| n.strip_suffix(".ptx"))
        .unwrap_or_else(|| panic!("entry name {}", names[0]));
    assert!(
        hash.len() == 16 && hash.bytes().all(|b| b.is_ascii_hexdigit()),
        "64-bit hex hash in {}",
        names[0]
    );

    // A compiler that would give something else proves the PTX comes from the disk.
    for _ in 0..2 {
        let (got, outcome, calls) = lookup(Some(&dir), &KEY, "// not this");
        assert_eq!((got.as_str(), outcome, calls), (PTX, CacheOutcome::Hit, 0));
    }
}

#[test]
fn every_key_part_matters() {
    let dir = common::scratch("ptx-keys");
    assert_eq!(lookup(Some(&dir), &KEY, PTX).1, CacheOutcome::Miss);
    let mut keys: Vec<Vec<&str>> = Vec::new();
    for (i, other) in [
        "extern \"C\" __global__ void k() { }",
        "--fmad=true",
        "compute_80",
        "nvrtc 12.9",
        "polyrsa 0.1.1",
    ]
    .into_iter()
    .enumerate()
    {
        let mut key = KEY.to_vec();
        key[i] = other;
        keys.push(key);
    }
    // Where the parts split, and how many there are, is part of the key.
    keys.push(vec!["ab", "c"]);
    keys.push(vec!["a", "bc"]);
    keys.push(vec!["abc"]);
    keys.push(vec!["ab", "c", ""]);
    keys.push(vec![]);
    keys.push(vec![""]);
    // A separator alone would confuse parts that contain it.
    keys.push(vec!["a\nb", "c"]);
    keys.push(vec!["a", "b\nc"]);
    keys.push(vec!["1:a", "b"]);
    keys.push(vec!["1:a\n1:b"]);
    for (i, key) in keys.iter().enumerate() {
        let ptx = format!("// key {i}\n");
        let (got, outcome, calls) = lookup(Some(&dir), key, &ptx);
        assert_eq!(
            (got.as_str(), outcome, calls),
            (ptx.as_str(), CacheOutcome::Miss, 1),
            "key {key:?}"
        );
    }
    assert_eq!(files(&dir).len(), keys.len() + 1, "one entry per key");
    // Each entry still serves its own key.
    assert_eq!(
        lookup(Some(&dir), &KEY, "x"),
        (PTX.into(), CacheOutcome::Hit, 0)
    );
    for (i, key) in keys.iter().enumerate() {
        let (got, outcome, _) = lookup(Some(&dir), key, "x");
        assert_eq!((got, outcome), (format!("// key {i}\n"), CacheOutcome::Hit));
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_flipped_ptx_byte_is_rebuilt() {
    let (dir, path) = fresh_entry("ptx-flip");
    let mut bytes = std::fs::read(&path).unwrap();
    let last = bytes.len() - 2; // inside the PTX, which ends the file
    bytes[last] ^= 0x01;
    std::fs::write(&path, &bytes).unwrap();
    assert_rebuilt(&dir, "PTX byte flipped");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn any_flipped_byte_anywhere_is_rebuilt() {
    // Header, key and PTX alike: including a change of case in a hex digit (bit 0x20).
    let (dir, path) = fresh_entry("ptx-flip-all");
    let good = std::fs::read(&path).unwrap();
    for i in 0..good.len() {
        for bit in [0x01, 0x20, 0x80] {
            let mut bytes = good.clone();
            bytes[i] ^= bit;
            std::fs::write(&path, &bytes).unwrap();
            let (got, outcome, calls) = lookup(Some(&dir), &KEY, PTX);
            assert_eq!(
                (got.as_str(), outcome, calls),
                (PTX, CacheOutcome::Rebuilt, 1),
                "byte {i} ^ {bit:#x}"
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_truncated_entry_is_rebuilt_at_every_length() {
    let (dir, path) = fresh_entry("ptx-truncate");
    let good = std::fs::read(&path).unwrap();
    for length in 0..good.len() {
        std::fs::write(&path, &good[..length]).unwrap();
        let (got, outcome, calls) = lookup(Some(&dir), &KEY, PTX);
        assert_eq!(
            (got.as_str(), outcome, calls),
            (PTX, CacheOutcome::Rebuilt, 1),
            "truncated to {length} of {} bytes",
            good.len()
        );
    }
    // And one byte too many.
    let mut longer = good.clone();
    longer.push(b'\n');
    std::fs::write(&path, &longer).unwrap();
    assert_rebuilt(&dir, "a byte appended");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_garbage_file_is_rebuilt() {
    let (dir, path) = fresh_entry("ptx-garbage");
    let good = String::from_utf8(std::fs::read(&path).unwrap()).unwrap();
    let header_end = good.find("ptx-length ").unwrap();
    let absurd = [
        "18446744073709551615",
        "18446744073709551616",
        "99999999999999999999999",
        "-1",
        "+0",
        "",
    ];
    let mut garbage: Vec<(String, Vec<u8>)> = vec![
        ("binary".into(), (0..=255u8).cycle().take(4096).collect()),
        ("text".into(), b"not a cache entry\n".to_vec()),
        ("magic only".into(), b"polyrsa ptx cache v1\n".to_vec()),
        ("invalid UTF-8".into(), vec![0xff, 0xfe, 0xc0, 0x80]),
    ];
    for length in absurd {
        let mut bytes = good.as_bytes()[..header_end].to_vec();
        bytes.extend_from_slice(format!("ptx-length {length}\nptx-fnv1a64 0\n").as_bytes());
        garbage.push((format!("ptx-length {length:?}"), bytes));
    }
    for (what, bytes) in garbage {
        std::fs::write(&path, &bytes).unwrap();
        assert_rebuilt(&dir, &what);
    }
    // A named pipe under the name must not be opened (that would wait for a writer forever).
    std::fs::remove_file(&path).unwrap();
    let made = std::process::Command::new("mkfifo").arg(&path).status();
    if made.is_ok_and(|s| s.success()) {
        assert_rebuilt(&dir, "a named pipe");
    } else {
        eprintln!("no mkfifo: the named pipe case is not checked");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn another_keys_entry_under_the_name_is_rebuilt() {
    let (dir, path) = fresh_entry("ptx-other-key");
    // The same length as KEY part for part: only the key text itself tells them apart.
    let other_key = [
        "extern \"C\" __global__ void j() {}",
        KEY[1],
        KEY[2],
        KEY[3],
        KEY[4],
    ];
    assert!(other_key.iter().zip(KEY).all(|(a, b)| a.len() == b.len()));
    assert_eq!(
        lookup(Some(&dir), &other_key, "// other\n").1,
        CacheOutcome::Miss
    );
    let other_path = dir.join(
        files(&dir)
            .into_iter()
            .find(|n| dir.join(n) != path)
            .unwrap(),
    );
    let other = std::fs::read(&other_path).unwrap();

    // Copied as it is: its stored key hash is not this key's.
    std::fs::write(&path, &other).unwrap();
    assert_rebuilt(&dir, "another key's entry copied over");

    // A hash collision, forged: its key hash line says this key's hash, only the stored key
    // text differs. Only comparing the whole key tells them apart.
    let hash_of = |p: &Path| {
        let name = p.file_name().unwrap().to_str().unwrap();
        name["kernels-".len()..name.len() - ".ptx".len()].to_string()
    };
    let forged = String::from_utf8(other.clone())
        .unwrap()
        .replace(&hash_of(&other_path), &hash_of(&path));
    assert_ne!(
        forged.as_bytes(),
        other.as_slice(),
        "the forgery changed the hash line"
    );
    std::fs::write(&path, forged).unwrap();
    assert_rebuilt(&dir, "another key's entry with this key's hash");

    // The other key's own entry was never touched.
    assert_eq!(
        lookup(Some(&dir), &other_key, "x"),
        ("// other\n".into(), CacheOutcome::Hit, 0)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn ptx_that_is_not_utf8_is_rebuilt_even_with_a_good_checksum() {
    let (dir, path) = fresh_entry("ptx-utf8");
    let good = std::fs::read(&path).unwrap();
    let ptx_start = good.len() - PTX.len();
    let checksum_line = format!("ptx-fnv1a64 {:016x}\n", fnv1a64(PTX.as_bytes()));
    let checksum_at = ptx_start - checksum_line.len();
    assert_eq!(
        &good[checksum_at..ptx_start],
        checksum_line.as_bytes(),
        "layout"
    );

    // An entry whose PTX is `ptx` (same length as PTX) with its checksum made to match.
    let forge = |ptx: &[u8]| {
        let mut bytes = good[..checksum_at].to_vec();
        bytes.extend_from_slice(format!("ptx-fnv1a64 {:016x}\n", fnv1a64(ptx)).as_bytes());
        bytes.extend_from_slice(ptx);
        bytes
    };
    // The forgery is sound when the PTX is text: so below only the UTF-8 check can refuse it.
    let other_text = "Q".repeat(PTX.len());
    std::fs::write(&path, forge(other_text.as_bytes())).unwrap();
    assert_eq!(
        lookup(Some(&dir), &KEY, PTX),
        (other_text, CacheOutcome::Hit, 0)
    );

    let mut not_text = PTX.as_bytes().to_vec();
    not_text[3] = 0xff;
    std::fs::write(&path, forge(&not_text)).unwrap();
    assert_rebuilt(&dir, "PTX not UTF-8");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_cache_that_cannot_be_written_is_uncached_with_the_ptx() {
    // No folder at all, or an empty path (which would mean the current folder).
    assert_eq!(
        lookup(None, &KEY, PTX),
        (PTX.into(), CacheOutcome::Uncached, 1)
    );
    assert_eq!(
        lookup(Some(Path::new("")), &KEY, PTX),
        (PTX.into(), CacheOutcome::Uncached, 1)
    );

    // The folder's parent is a file: the folder cannot be created.
    let base = common::scratch("ptx-uncached");
    std::fs::create_dir_all(&base).unwrap();
    let file = base.join("a-file");
    std::fs::write(&file, "not a folder").unwrap();
    for dir in [file.join("cache"), file.join("deeper").join("cache")] {
        for _ in 0..2 {
            assert_eq!(
                lookup(Some(&dir), &KEY, PTX),
                (PTX.into(), CacheOutcome::Uncached, 1),
                "{}",
                dir.display()
            );
        }
    }
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "not a folder");

    // The entry's name is taken by a folder that a rename cannot replace: no temporary is left.
    let dir = base.join("blocked");
    let (_, path) = fresh_entry("ptx-uncached-probe");
    std::fs::create_dir_all(dir.join(path.file_name().unwrap()).join("inside")).unwrap();
    for _ in 0..2 {
        assert_eq!(
            lookup(Some(&dir), &KEY, PTX),
            (PTX.into(), CacheOutcome::Uncached, 1)
        );
    }
    assert_eq!(files(&dir).len(), 1, "no temporary left: {:?}", files(&dir));

    // A read-only folder: only where permissions bind (not for root, who writes anyway).
    let read_only = base.join("read-only");
    std::fs::create_dir_all(&read_only).unwrap();
    set_mode(&read_only, 0o555);
    let probe = read_only.join("probe");
    if std::fs::write(&probe, "").is_ok() {
        let _ = std::fs::remove_file(&probe);
        eprintln!("running as root: the read-only folder case is not checked");
    } else {
        assert_eq!(
            lookup(Some(&read_only), &KEY, PTX),
            (PTX.into(), CacheOutcome::Uncached, 1)
        );
    }
    set_mode(&read_only, 0o755);
    let _ = std::fs::remove_dir_all(&base);
    let _ = std::fs::remove_dir_all(common::scratch("ptx-uncached-probe"));
}

fn set_mode(path: &Path, mode: u32) {
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(mode)).unwrap();
}

#[test]
fn compile_errors_propagate_and_store_nothing() {
    let dir = common::scratch("ptx-error");
    for folder in [None, Some(dir.as_path())] {
        let result = cached_ptx(folder, &KEY, || {
            Err(Error::Failed("NVRTC could not compile: line 1".into()))
        });
        match result {
            Err(Error::Failed(message)) => assert_eq!(message, "NVRTC could not compile: line 1"),
            other => panic!("expected the compiler's error, got {other:?}"),
        }
    }
    assert!(
        !dir.exists() || files(&dir).is_empty(),
        "nothing stored after a failed compile"
    );
    assert_eq!(
        lookup(Some(&dir), &KEY, PTX),
        (PTX.into(), CacheOutcome::Miss, 1)
    );

    // A failed rebuild leaves the damaged entry to be rebuilt next time, and is still an error.
    let path = dir.join(&files(&dir)[0]);
    std::fs::write(&path, "damaged").unwrap();
    let result = cached_ptx(Some(&dir), &KEY, || Err(Error::Input("bad".into())));
    assert!(matches!(result, Err(Error::Input(m)) if m == "bad"));
    assert_rebuilt(&dir, "after a failed rebuild");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Puts the environment variables back when the test ends, passing or not.
struct SavedEnv(Vec<(&'static str, Option<OsString>)>);

impl Drop for SavedEnv {
    fn drop(&mut self) {
        for (name, value) in &self.0 {
            match value {
                Some(v) => std::env::set_var(name, v),
                None => std::env::remove_var(name),
            }
        }
    }
}

/// All the environment cases in one test: variables are process-wide and tests run in threads.
#[test]
fn default_dir_follows_the_environment() {
    const VARS: [&str; 3] = ["POLYRSA_CACHE_DIR", "XDG_CACHE_HOME", "HOME"];
    let _saved = SavedEnv(VARS.iter().map(|&v| (v, std::env::var_os(v))).collect());
    let set = |values: [Option<&str>; 3]| {
        for (name, value) in VARS.iter().zip(values) {
            match value {
                Some(v) => std::env::set_var(name, v),
                None => std::env::remove_var(name),
            }
        }
    };
    let cases: [([Option<&str>; 3], Option<&str>); 9] = [
        (
            [Some("/c/mine"), Some("/xdg"), Some("/home/u")],
            Some("/c/mine"),
        ),
        ([Some("relative/ok"), None, None], Some("relative/ok")),
        ([Some(""), Some("/xdg"), Some("/home/u")], None),
        ([None, Some("/xdg"), Some("/home/u")], Some("/xdg/polyrsa")),
        (
            [None, Some(""), Some("/home/u")],
            Some("/home/u/.cache/polyrsa"),
        ),
        (
            [None, Some("rel"), Some("/home/u")],
            Some("/home/u/.cache/polyrsa"),
        ),
        (
            [None, None, Some("/home/u")],
            Some("/home/u/.cache/polyrsa"),
        ),
        ([None, None, Some("")], None),
        ([None, None, None], None),
    ];
    for (values, expected) in cases {
        set(values);
        assert_eq!(
            default_dir(),
            expected.map(PathBuf::from),
            "POLYRSA_CACHE_DIR, XDG_CACHE_HOME, HOME = {values:?}"
        );
    }

    // Caching off end to end: compiled every time, nothing written under HOME or XDG.
    let base = common::scratch("ptx-env");
    let (xdg, home) = (base.join("xdg"), base.join("home"));
    set([Some(""), xdg.to_str(), home.to_str()]);
    for _ in 0..2 {
        assert_eq!(
            lookup(default_dir().as_deref(), &KEY, PTX),
            (PTX.into(), CacheOutcome::Uncached, 1)
        );
    }
    assert!(!xdg.exists() && !home.exists(), "nothing written");
    // And on once the variable names a folder.
    let mine = base.join("mine");
    set([mine.to_str(), xdg.to_str(), home.to_str()]);
    assert_eq!(
        lookup(default_dir().as_deref(), &KEY, PTX).1,
        CacheOutcome::Miss
    );
    assert_eq!(
        lookup(default_dir().as_deref(), &KEY, PTX).1,
        CacheOutcome::Hit
    );
    assert!(mine.exists() && !xdg.exists() && !home.exists());
    let _ = std::fs::remove_dir_all(&base);
}
