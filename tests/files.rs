//! Files and resources at their limits (issue 26, items 4, 12, 14 and 15): `bench --out` never
//! replaces a run's results.json unasked, a shape file is read up to a stated size, a tiny draw
//! window finishes, a file past `ulimit -f` and a full stdout are errors that say so, and the
//! temporaries of a killed writer are swept.

mod common;
use common::{names, polyrsa, polyrsa_binary, run_into, scratch};

use std::process::{Command, Output, Stdio};

fn stderr_of(output: &Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

/// `bash -c "SETUP; exec polyrsa ARGS..."`: polyrsa under a shell's limit (`ulimit`).
fn polyrsa_under(setup: &str, args: &[&str]) -> Output {
    Command::new("bash")
        .arg("-c")
        .arg(format!("{setup}; exec \"$0\" \"$@\""))
        .arg(polyrsa_binary())
        .args(args)
        .output()
        .expect("bash runs")
}

#[test]
fn bench_out_refuses_a_runs_folder_without_force() {
    let dir = scratch("bench-over-run");
    run_into(&dir, &["--world", "8"]);
    let before = std::fs::read(dir.join("results.json")).unwrap();
    let bench = |extra: &[&str]| {
        let mut args = vec![
            "bench",
            "sweep",
            "--worlds",
            "6",
            "--added",
            "64",
            "--thresholds",
            "0.5",
            "--trials",
            "1",
            "--backend",
            "cpu",
            "--out",
            dir.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        polyrsa(&args)
    };
    let refused = bench(&[]);
    assert_eq!(refused.status.code(), Some(2), "{}", stderr_of(&refused));
    assert!(
        stderr_of(&refused).contains("--force"),
        "{}",
        stderr_of(&refused)
    );
    assert_eq!(std::fs::read(dir.join("results.json")).unwrap(), before);
    assert!(dir.join("packing.csv").exists());

    let forced = bench(&["--force"]);
    assert!(forced.status.success(), "{}", stderr_of(&forced));
    let results: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("results.json")).unwrap()).unwrap();
    assert!(results.get("series").is_none(), "a bench's results.json");
    // the run's packing is gone with its results: the folder is the bench's alone
    assert!(!dir.join("packing.csv").exists());

    // a bench's own earlier folder is rewritten without --force
    let again = bench(&[]);
    assert!(again.status.success(), "{}", stderr_of(&again));
}

#[test]
fn a_shape_file_past_the_size_limit_is_refused_naming_it() {
    let dir = scratch("shape-size");
    std::fs::create_dir_all(&dir).unwrap();
    // one byte past 16 MiB: sparse, so it costs no disk
    let big = dir.join("big.json");
    let file = std::fs::File::create(&big).unwrap();
    file.set_len(polyrsa::shape::MAX_SHAPE_FILE_BYTES + 1)
        .unwrap();
    drop(file);
    let out = dir.join("out");
    for path in [big.to_str().unwrap(), "/dev/zero"] {
        // the address-space limit turns an unbounded read into a quick failure, not a host
        // out of memory, should the cap ever go
        let output = polyrsa_under(
            "ulimit -v 4000000",
            &[
                "run",
                "--backend",
                "cpu",
                "--shape-file",
                path,
                "--out",
                out.to_str().unwrap(),
            ],
        );
        let message = stderr_of(&output);
        assert_eq!(output.status.code(), Some(2), "{path}: {message}");
        assert!(message.contains("--shape-file"), "{message}");
        assert!(message.contains(path), "{message}");
        assert!(message.contains("16 MiB"), "{message}");
    }
}

/// A window a millionth of a length wide over a disk (whose radius is then billions of pixels)
/// is drawn, and a smaller one is refused naming --window. The watchdog only tells a hang (the
/// drawing of such a circle took minutes per disk) from an answer; it is no timing claim.
#[test]
fn a_tiny_draw_window_finishes_and_a_smaller_one_is_refused() {
    let dir = scratch("draw-window");
    run_into(&dir, &["--world", "8"]);
    let packing = std::fs::read_to_string(dir.join("packing.csv")).unwrap();
    let row: Vec<f64> = packing
        .lines()
        .nth(1)
        .unwrap()
        .split(',')
        .map(|v| v.parse().unwrap())
        .collect();
    // a figure's centre is inside one of its disks (the dimer's disks overlap there)
    let (x, y) = (row[0], row[1]);
    let window = |half: f64| format!("{},{},{},{}", x - half, y - half, x + half, y + half);
    let pictures = dir.join("pictures");
    let args = |window: &str| {
        vec![
            "draw".to_string(),
            dir.display().to_string(),
            "--window".to_string(),
            window.to_string(),
            "--width".to_string(),
            "8000".to_string(),
            "--format".to_string(),
            "png".to_string(),
            "--bounding-circles".to_string(),
            "--out".to_string(),
            pictures.display().to_string(),
        ]
    };
    let mut child = Command::new(polyrsa_binary())
        .args(args(&window(5e-7)))
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let watchdog = std::time::Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if watchdog.elapsed() > std::time::Duration::from_secs(300) {
            let _ = child.kill();
            let _ = child.wait();
            panic!("draw --window {} did not finish", window(5e-7));
        }
        std::thread::sleep(std::time::Duration::from_millis(100));
    };
    assert!(status.success());
    assert!(pictures.join("packing.png").exists());

    let refused = polyrsa(
        &args(&window(5e-8))
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>(),
    );
    assert_eq!(refused.status.code(), Some(2));
    let message = stderr_of(&refused);
    assert!(message.contains("--window"), "{message}");
    assert!(message.contains("at least"), "{message}");
    // a window beside the world (8 x 8) would draw an empty picture: refused, saying where the
    // packing is
    let refused = polyrsa(
        &args("20,20,30,30")
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>(),
    );
    assert_eq!(refused.status.code(), Some(2));
    let message = stderr_of(&refused);
    assert!(
        message.contains("--window 20,20,30,30: outside the packing"),
        "{message}"
    );
    assert!(message.contains("[0, 8] x [0, 8]"), "{message}");
}

/// stdout redirected to a full disk (/dev/full: every write fails with ENOSPC): the files are
/// written, and the run exits 3 saying its report is incomplete instead of exiting 0.
#[test]
fn a_full_stdout_is_an_error() {
    let dir = scratch("full-stdout");
    let full = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .expect("/dev/full");
    let output = Command::new(polyrsa_binary())
        .args([
            "run",
            "--backend",
            "cpu",
            "--quiet",
            "--world",
            "8",
            "--out",
        ])
        .arg(dir.path())
        .stdout(full)
        .output()
        .unwrap();
    let message = stderr_of(&output);
    assert_eq!(output.status.code(), Some(3), "{message}");
    assert!(message.contains("stdout"), "{message}");
    assert!(dir.join("packing.csv").exists());
}

/// A file past `ulimit -f` fails its write with EFBIG (SIGXFSZ ignored), and the run exits 3
/// naming the file, as for a full disk, instead of dying of the signal without a word.
#[test]
fn a_file_past_the_size_limit_is_an_error_naming_it() {
    let dir = scratch("ulimit-f");
    // bash counts -f in KiB: the packing's state and packing files are larger
    let output = polyrsa_under(
        "ulimit -f 4",
        &[
            "run",
            "--backend",
            "cpu",
            "--quiet",
            "--world",
            "20",
            "--out",
            dir.to_str().unwrap(),
        ],
    );
    let message = stderr_of(&output);
    assert_eq!(
        output.status.code(),
        Some(3),
        "{:?}: {message}",
        output.status
    );
    assert!(message.contains(&dir.display().to_string()), "{message}");
    assert!(message.contains("too large"), "{message}");
}

/// The pid of a process that has ended.
fn ended_pid() -> u32 {
    let mut child = Command::new("true").spawn().unwrap();
    let pid = child.id();
    child.wait().unwrap();
    pid
}

/// A writer killed mid-write (SIGKILL) leaves `NAME.tmpPID`; the next polyrsa writing into the
/// folder removes it, and keeps the temporaries of a writer still running and other files.
#[test]
fn temporaries_of_ended_writers_are_removed() {
    let dir = scratch("stale-temporaries");
    std::fs::create_dir_all(&dir).unwrap();
    let dead = format!("results.json.tmp{}", ended_pid());
    let live = format!("packing.csv.tmp{}", std::process::id());
    for name in [&dead, &live, &"notes.tmp".to_string()] {
        std::fs::write(dir.join(name), b"half a file").unwrap();
    }
    run_into(&dir, &["--world", "8"]);
    let left = names(&dir);
    assert!(!left.contains(&dead), "{left:?}");
    assert!(left.contains(&live), "{left:?}");
    assert!(left.contains(&"notes.tmp".to_string()), "{left:?}");
}

/// A test's scratch folder goes when the test ends, and also when it fails: test runs leave
/// nothing in the temporary folder.
#[test]
fn scratch_folders_are_removed_also_when_a_test_fails() {
    let kept = {
        let dir = scratch("guard-ends");
        std::fs::create_dir_all(dir.join("inner")).unwrap();
        std::fs::write(dir.join("inner/file"), b"x").unwrap();
        dir.to_path_buf()
    };
    assert!(!kept.exists(), "{}", kept.display());
    let dir = scratch("guard-fails");
    std::fs::create_dir_all(&dir).unwrap();
    let failing = dir.to_path_buf();
    std::panic::catch_unwind(move || {
        let _dir = dir;
        panic!("a failing test");
    })
    .expect_err("it failed");
    assert!(!failing.exists(), "{}", failing.display());
}
