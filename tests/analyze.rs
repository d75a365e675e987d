//! `polyrsa analyze` end to end: the physics of disks (theta_sat, Feder's d, g(r)), pooling,
//! and the refusals.

mod common;
use common::{polyrsa, read_csv, run_into, scratch};

use std::path::Path;

fn analyze(dirs: &[&Path], extra: &[&str]) -> serde_json::Value {
    let mut args = vec!["analyze", "--json", "--no-pictures"];
    let names: Vec<String> = dirs.iter().map(|d| d.display().to_string()).collect();
    args.extend(names.iter().map(String::as_str));
    args.extend_from_slice(extra);
    let output = polyrsa(&args);
    assert!(
        output.status.success(),
        "polyrsa {args:?}: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    serde_json::from_slice(&output.stdout).expect("analysis.json on stdout")
}

fn number(v: &serde_json::Value, what: &str) -> f64 {
    v.as_f64()
        .unwrap_or_else(|| panic!("{what} is not a number: {v}"))
}

/// 20 packings of about 62,000 disks: theta_sat and Feder's exponent d = 2 within 2 standard
/// errors, g(r) zero below contact and 1 far away.
#[test]
fn disks_match_the_literature() {
    let dir = scratch("analyze-disks");
    run_into(
        &dir,
        &["--shape", "disk", "--world", "300", "--collectors", "20"],
    );
    let a = analyze(&[&dir], &[]);
    assert_eq!(a["packings"], 20);
    assert_eq!(a["saturated"], 20);
    let theta = number(&a["theta"]["mean"], "theta.mean");
    let theta_se = number(&a["theta"]["se"], "theta.se");
    assert!(
        (theta - 0.5470735).abs() <= 2.0 * theta_se,
        "theta_sat {theta} +- {theta_se}"
    );
    let k = &a["kinetics"];
    let d = number(&k["d"], "kinetics.d");
    let d_se = number(&k["d_se"], "kinetics.d_se");
    assert!(d_se > 0.0 && d_se < 0.2, "d_se {d_se}");
    assert!((d - 2.0).abs() <= 2.0 * d_se, "d = {d} +- {d_se}");
    let theta_inf = number(&k["theta_inf"], "kinetics.theta_inf");
    let theta_inf_se = number(&k["theta_inf_se"], "kinetics.theta_inf_se");
    assert!(
        (theta_inf - 0.5470735).abs() <= 2.0 * theta_inf_se,
        "theta_inf {theta_inf} +- {theta_inf_se}"
    );
    let window = k["window"].as_array().unwrap();
    assert!(number(&window[0], "t0") < number(&window[1], "t1"));
    assert!(
        k["caveat"].is_null(),
        "a world of 300^2 reaches the asymptotic regime"
    );

    let out = dir.join("analysis");
    let g = read_csv(&out.join("g_r.csv"));
    // columns r, r_over_diameter, g: no two disks closer than a diameter
    for row in g.iter().filter(|row| row[1] < 0.99) {
        assert_eq!(row[2], 0.0, "g at r/D = {}", row[1]);
    }
    let far: Vec<f64> = g.iter().filter(|r| r[1] >= 4.0).map(|r| r[2]).collect();
    let mean = far.iter().sum::<f64>() / far.len() as f64;
    assert!((mean - 1.0).abs() < 0.01, "g over 4..5 diameters: {mean}");
    let peak = g.iter().map(|r| r[2]).fold(0.0, f64::max);
    assert!(peak > 1.5, "the contact peak of g: {peak}");
    // theta(t) rises to theta_sat
    let curve = read_csv(&out.join("theta_t.csv"));
    assert!(curve
        .windows(2)
        .all(|w| w[1][1] >= w[0][1] && w[1][0] > w[0][0]));
    assert!((curve.last().unwrap()[1] - theta).abs() < 1e-12);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Seeds 0-29 and 30-59 in two folders pool to exactly the one 60-packing run.
#[test]
fn pooling_two_folders_equals_one_run() {
    let (a, b, all) = (scratch("pool-a"), scratch("pool-b"), scratch("pool-all"));
    let common = ["--shape", "disk", "--world", "30"];
    run_into(&a, &[&common[..], &["--collectors", "30"]].concat());
    run_into(
        &b,
        &[&common[..], &["--collectors", "30", "--seed", "30"]].concat(),
    );
    run_into(&all, &[&common[..], &["--collectors", "60"]].concat());
    let pooled_out = scratch("pool-out");
    let mut pooled = analyze(&[&b, &a], &["--out", pooled_out.to_str().unwrap()]);
    let mut single = analyze(&[&all], &[]);
    for v in [&mut pooled, &mut single] {
        v.as_object_mut().unwrap().remove("folders");
    }
    assert_eq!(pooled, single);
    assert_eq!(pooled["packings"], 60);
    for file in ["theta_t.csv", "g_r.csv"] {
        assert_eq!(
            std::fs::read(pooled_out.join(file)).unwrap(),
            std::fs::read(all.join("analysis").join(file)).unwrap(),
            "{file}"
        );
    }
    // a world this small cannot reach the asymptotic regime, and says so
    let caveat = pooled["kinetics"]["caveat"].as_str().unwrap_or("");
    assert!(caveat.contains("larger world"), "{pooled}");
    for dir in [a, b, all, pooled_out] {
        let _ = std::fs::remove_dir_all(dir);
    }
}

fn refused(args: &[&str]) -> String {
    let output = polyrsa(args);
    assert_eq!(
        output.status.code(),
        Some(2),
        "polyrsa {args:?} must be refused"
    );
    String::from_utf8_lossy(&output.stderr).into_owned()
}

#[test]
fn mixed_configurations_and_repeated_seeds_are_refused_naming_both_folders() {
    let (disks, dimers, again) = (
        scratch("mix-disk"),
        scratch("mix-dimer"),
        scratch("mix-again"),
    );
    run_into(
        &disks,
        &["--shape", "disk", "--world", "20", "--collectors", "2"],
    );
    run_into(
        &dimers,
        &[
            "--shape",
            "dimer_x05",
            "--world",
            "20",
            "--collectors",
            "2",
            "--seed",
            "5",
        ],
    );
    run_into(&again, &["--shape", "disk", "--world", "20", "--seed", "1"]);
    let out = scratch("mix-out");
    let (d, m, g, o) = (
        disks.to_str().unwrap(),
        dimers.to_str().unwrap(),
        again.to_str().unwrap(),
        out.to_str().unwrap(),
    );
    let message = refused(&["analyze", d, m, "--out", o]);
    assert!(
        message.contains(d) && message.contains(m) && message.contains("shape"),
        "{message}"
    );
    let message = refused(&["analyze", d, g, "--out", o]);
    assert!(
        message.contains("seed 1") && message.contains(d) && message.contains(g),
        "{message}"
    );
    let message = refused(&["analyze", d, g]);
    assert!(message.contains("--out"), "{message}");
    for dir in [disks, dimers, again, out] {
        let _ = std::fs::remove_dir_all(dir);
    }
}

/// Unsaturated packings are left out of every statistic and counted.
#[test]
fn unsaturated_packings_are_excluded_and_counted() {
    let dir = scratch("analyze-partial");
    run_into(
        &dir,
        &[
            "--shape",
            "disk",
            "--world",
            "30",
            "--collectors",
            "12",
            "--max-iterations",
            "9",
        ],
    );
    let results: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("results.json")).unwrap()).unwrap();
    let runs = results["runs"].as_array().unwrap();
    let saturated: Vec<f64> = runs
        .iter()
        .filter(|r| r["summary"]["saturated"] == true)
        .map(|r| number(&r["summary"]["density"], "density"))
        .collect();
    assert!(
        !saturated.is_empty() && saturated.len() < runs.len(),
        "the case needs both kinds"
    );
    let a = analyze(&[&dir], &[]);
    assert_eq!(a["packings"], 12);
    assert_eq!(a["saturated"], saturated.len());
    let mean = saturated.iter().sum::<f64>() / saturated.len() as f64;
    assert!((number(&a["theta"]["mean"], "theta.mean") - mean).abs() < 1e-15);
    // and the run's own series summary agrees (one statistics code)
    assert_eq!(a["theta"], results["series"]["theta"]);
    let _ = std::fs::remove_dir_all(&dir);

    let none = scratch("analyze-none");
    run_into(
        &none,
        &["--shape", "disk", "--world", "30", "--max-iterations", "2"],
    );
    let message = refused(&["analyze", none.to_str().unwrap()]);
    assert!(
        message.contains("saturated") && message.contains("--resume"),
        "{message}"
    );
    let _ = std::fs::remove_dir_all(&none);
}

/// A shape with an orientation gets the orientational correlation and a uniform angle check;
/// pictures are written.
#[test]
fn dimers_get_orientations_and_pictures() {
    let dir = scratch("analyze-dimers");
    run_into(
        &dir,
        &["--shape", "dimer_x05", "--world", "40", "--collectors", "8"],
    );
    let output = polyrsa(&["analyze", dir.to_str().unwrap()]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let table = String::from_utf8_lossy(&output.stdout);
    assert!(
        table.contains("theta_sat") && table.contains("angles"),
        "{table}"
    );
    let out = dir.join("analysis");
    let a: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("analysis.json")).unwrap()).unwrap();
    assert_eq!(a["angles"]["order"], 2);
    assert_eq!(a["angles"]["uniform"], true, "{}", a["angles"]);
    let g = read_csv(&out.join("g_r.csv"));
    assert_eq!(g[0].len(), 4, "r, r_over_diameter, g, orientation");
    for name in ["theta_t", "approach", "g_r", "angles"] {
        for ext in ["png", "svg"] {
            let path = out.join(format!("{name}.{ext}"));
            assert!(
                std::fs::metadata(&path).is_ok_and(|m| m.len() > 1000),
                "{}",
                path.display()
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// A narrow world (fewer than three buckets across) counts every pair once, by its minimum
/// image: g(r) is 0 below contact and near 1 at large r, as in a square world.
#[test]
fn a_narrow_world_gets_the_same_g() {
    let dir = scratch("analyze-narrow");
    run_into(
        &dir,
        &["--shape", "disk", "--world", "200x9", "--collectors", "10"],
    );
    let a = analyze(&[&dir], &[]);
    assert_eq!(
        number(&a["g_r_max"], "g_r_max"),
        4.5,
        "capped at half the narrow side"
    );
    let g = read_csv(&dir.join("analysis").join("g_r.csv"));
    for row in g.iter().filter(|row| row[1] < 0.99) {
        assert_eq!(row[2], 0.0, "g at r/D = {}", row[1]);
    }
    let far: Vec<f64> = g.iter().filter(|r| r[1] >= 3.0).map(|r| r[2]).collect();
    let mean = far.iter().sum::<f64>() / far.len() as f64;
    assert!((mean - 1.0).abs() < 0.03, "g over 3..4.5 diameters: {mean}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Rewrites the first run of DIR/results.json through `edit`.
fn edit_results(dir: &Path, edit: &dyn Fn(&mut serde_json::Value)) {
    let path = dir.join("results.json");
    let mut results: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    edit(&mut results["runs"][0]);
    std::fs::write(&path, serde_json::to_string_pretty(&results).unwrap()).unwrap();
}

/// Issue 26, item 9: rows that results.json cannot explain are refused naming the file and
/// the rows, not analysed (49 duplicated rows gave g(0.01) = 74.7 with exit 0).
#[test]
fn rows_that_results_json_cannot_explain_are_refused() {
    let dir = scratch("analyze-duplicated-rows");
    run_into(&dir, &["--world", "20", "--seed", "3"]);
    let d = dir.to_str().unwrap();
    // the untouched packing is analysed
    let clean = analyze(&[&dir], &[]);
    assert_eq!(clean["saturated"], 1, "{clean}");
    let packing = dir.join("packing.csv");
    let text = std::fs::read_to_string(&packing).unwrap();
    let duplicated: String = text
        .lines()
        .skip(1)
        .take(49)
        .map(|l| format!("{l}\n"))
        .collect();
    std::fs::write(&packing, format!("{text}{duplicated}")).unwrap();
    // rows against results.json's count
    let message = refused(&["analyze", d, "--no-pictures"]);
    assert!(
        message.contains(packing.to_str().unwrap()) && message.contains("fig_num"),
        "{message}"
    );
    // the count and density changed to match: the duplicates overlap their originals
    edit_results(&dir, &|run| {
        let fig_num = run["summary"]["fig_num"].as_u64().unwrap() + 49;
        let density = run["summary"]["density"].as_f64().unwrap();
        let old = fig_num - 49;
        run["summary"]["fig_num"] = fig_num.into();
        run["summary"]["density"] = (density * fig_num as f64 / old as f64).into();
    });
    let message = refused(&["analyze", d, "--no-pictures"]);
    let rows = text.lines().count() - 1;
    assert!(
        message.contains(packing.to_str().unwrap())
            && message.contains(&format!("rows 1 and {}", rows + 1))
            && message.contains("49 overlapping pairs"),
        "{message}"
    );
    // one row moved onto its neighbour's place overlaps too, with the counts untouched
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    lines[2] = lines[1].clone();
    std::fs::write(&packing, lines.join("\n") + "\n").unwrap();
    edit_results(&dir, &|run| {
        let fig_num = run["summary"]["fig_num"].as_u64().unwrap() - 49;
        let density = run["summary"]["density"].as_f64().unwrap();
        run["summary"]["fig_num"] = fig_num.into();
        run["summary"]["density"] = (density * fig_num as f64 / (fig_num + 49) as f64).into();
    });
    let message = refused(&["analyze", d, "--no-pictures"]);
    assert!(message.contains("rows 1 and 2 overlap"), "{message}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue 26, item 10: a damaged geometry in results.json is refused naming the field (a
/// cell_size of 10000 aborted analyze for memory, 1e200 panicked).
#[test]
fn a_damaged_geometry_is_refused_naming_the_field() {
    let dir = scratch("analyze-bad-geometry");
    run_into(&dir, &["--world", "20"]);
    let d = dir.to_str().unwrap();
    for (field, value, says) in [
        ("cell_size", serde_json::json!(10000.0), "cell_size"),
        ("cell_size", serde_json::json!(1e200), "cell_size 1e200"),
        ("cell_size", serde_json::json!(0.5), "enclosing diameter"),
        ("fig_area", serde_json::json!(-1.0), "fig_area"),
        ("fig_radiuses", serde_json::json!([0.25]), "fig_radiuses"),
    ] {
        let backup = std::fs::read_to_string(dir.join("results.json")).unwrap();
        edit_results(&dir, &|run| run["configuration"][field] = value.clone());
        let message = refused(&["analyze", d, "--no-pictures"]);
        assert!(
            message.contains("results.json") && message.contains(says),
            "{field} = {value}: {message}"
        );
        std::fs::write(dir.join("results.json"), backup).unwrap();
    }
    let _ = std::fs::remove_dir_all(&dir);
}
