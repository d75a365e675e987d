//! Pictures (issue 4): `draw`, `run --snapshots`, `plot`, `compare`. PNGs are decoded and their
//! colours counted: the shape colour must cover about the packing's density, the stages must
//! differ as the algorithm says, and every chart must have drawn its bars and lines.

mod common;
use common::{polyrsa, run_into, scratch};

use std::path::{Path, PathBuf};

use polyrsa::pictures::compare;
use polyrsa::pictures::compare::CompareRequest;
use polyrsa::pictures::draw;
use polyrsa::pictures::draw::DrawRequest;
use polyrsa::pictures::plot;
use polyrsa::pictures::plot::PlotRequest;
use polyrsa::pictures::snapshot;
use polyrsa::pictures::{tick_label, tick_labels, Format, PixelBox, Ticks, Written};
use polyrsa::results::{self, Statistics};

/// A results.json written by hand in the thesis code's schema (only its keys, its spellings:
/// no `added`/`time` per iteration, no `saturated`); not output of the thesis code itself.
fn fixture() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/thesis_schema_handmade.json")
}

struct Image {
    width: u32,
    height: u32,
    rgb: Vec<u8>,
}

impl Image {
    fn read(path: &Path) -> Image {
        let decoder = png::Decoder::new(std::fs::File::open(path).expect("the PNG exists"));
        let mut reader = decoder.read_info().expect("a PNG");
        let mut buffer = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut buffer).expect("one frame");
        assert_eq!(info.color_type, png::ColorType::Rgb, "{}", path.display());
        buffer.truncate(info.buffer_size());
        Image {
            width: info.width,
            height: info.height,
            rgb: buffer,
        }
    }

    fn pixel(&self, x: i32, y: i32) -> (u8, u8, u8) {
        let i = (y as usize * self.width as usize + x as usize) * 3;
        (self.rgb[i], self.rgb[i + 1], self.rgb[i + 2])
    }

    /// Pixels in `area` (all of the image if None) for which `test` holds.
    fn count(&self, area: Option<PixelBox>, test: impl Fn((u8, u8, u8)) -> bool) -> usize {
        let b = area.unwrap_or(PixelBox {
            left: 0,
            top: 0,
            right: self.width as i32,
            bottom: self.height as i32,
        });
        let mut n = 0;
        for y in b.top.max(0)..b.bottom.min(self.height as i32) {
            for x in b.left.max(0)..b.right.min(self.width as i32) {
                n += usize::from(test(self.pixel(x, y)));
            }
        }
        n
    }

    fn distinct_colours(&self) -> usize {
        let mut colours: Vec<[u8; 3]> = self.rgb.chunks(3).map(|c| [c[0], c[1], c[2]]).collect();
        colours.sort_unstable();
        colours.dedup();
        colours.len()
    }
}

/// Close to one of the pictures' colours (fill or edge).
fn near(p: (u8, u8, u8), c: (u8, u8, u8), tolerance: i32) -> bool {
    (p.0 as i32 - c.0 as i32).abs() <= tolerance
        && (p.1 as i32 - c.1 as i32).abs() <= tolerance
        && (p.2 as i32 - c.2 as i32).abs() <= tolerance
}
const PLACED: [(u8, u8, u8); 2] = [(214, 39, 40), (120, 10, 10)];
const IMAGE: [(u8, u8, u8); 2] = [(44, 160, 44), (10, 90, 10)];
const NEW: [(u8, u8, u8); 2] = [(31, 119, 180), (8, 48, 107)];
fn is_any(p: (u8, u8, u8), colours: &[(u8, u8, u8)]) -> bool {
    colours.iter().any(|&c| near(p, c, 12))
}

fn draw_args(dir: &Path) -> DrawRequest {
    DrawRequest {
        dir: dir.to_path_buf(),
        iteration: None,
        seed: None,
        cells: false,
        bounding_circles: false,
        window: None,
        width: 700,
        out: None,
        format: vec![Format::Png, Format::Svg],
    }
}

fn png_of(written: &[Written], name: &str) -> Written {
    written
        .iter()
        .find(|w| {
            w.path
                .file_name()
                .is_some_and(|n| n.to_string_lossy() == name)
        })
        .unwrap_or_else(|| {
            panic!(
                "{name} among {:?}",
                written.iter().map(|w| &w.path).collect::<Vec<_>>()
            )
        })
        .clone()
}

fn density_of(dir: &Path) -> f64 {
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("results.json")).unwrap()).unwrap();
    json["runs"][0]["summary"]["density"].as_f64().unwrap()
}

#[test]
fn a_drawn_packing_covers_its_density_in_the_shape_colours() {
    let dir = scratch("final");
    run_into(&dir, &["--world", "10", "--added", "1024"]);
    let density = density_of(&dir);
    let written = draw::draw(&draw_args(&dir)).expect("draw");
    let png = png_of(&written, "packing.png");
    let image = Image::read(&png.path);
    assert_eq!((image.width, image.height), png.size);
    assert!(
        image.width == 700 && image.height > 400,
        "{}x{}",
        image.width,
        image.height
    );
    let area = png.data_area.expect("a data area");
    let total = ((area.right - area.left) * (area.bottom - area.top)) as f64;
    let placed = image.count(Some(area), |p| is_any(p, &PLACED)) as f64;
    let images = image.count(Some(area), |p| is_any(p, &IMAGE)) as f64;
    // red originals plus the green images of what crosses an edge tile the world once
    let covered = (placed + images) / total;
    assert!(
        (covered - density).abs() < 0.05,
        "shape pixels cover {covered:.3}, density {density:.3}"
    );
    assert!(
        images > 0.01 * total,
        "periodic images are drawn ({images} pixels)"
    );
    // pictures are drawn under a temporary name and renamed: none may be left behind
    let folder = png.path.parent().unwrap();
    let leftovers: Vec<_> = std::fs::read_dir(folder)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().starts_with(".partial-"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
    let svg = std::fs::read_to_string(png_of(&written, "packing.svg").path).unwrap();
    assert!(
        svg.starts_with("<svg") && svg.matches("<circle").count() > 200,
        "the SVG holds the disks"
    );
    assert!(svg.contains("length units"), "the SVG has its axis titles");
}

/// A free or walled box is drawn with its edge and without periodic images: a free box's
/// shapes reach past its edge (the window is wider by the enclosing radius), a walled box's
/// stay inside, and neither has a green image pixel.
#[test]
fn a_free_or_walled_box_shows_its_edge_and_wraps_nothing() {
    for (boundary, reaches_out) in [("free", true), ("wall", false)] {
        let dir = scratch(&format!("box-{boundary}"));
        run_into(&dir, &["--world", "12x8", "--boundary", boundary]);
        let mut args = draw_args(&dir);
        args.format = vec![Format::Png];
        let png = png_of(&draw::draw(&args).unwrap(), "packing.png");
        let image = Image::read(&png.path);
        let area = png.data_area.unwrap();
        assert_eq!(
            image.count(Some(area), |p| is_any(p, &IMAGE)),
            0,
            "{boundary}"
        );
        // the window is [-R, 12 + R] wide, R = 1/2 for the dimer
        let scale = (area.right - area.left) as f64 / 13.0;
        let edge = area.left + (0.5 * scale).round() as i32;
        let margin = PixelBox {
            left: area.left,
            top: area.top,
            right: edge - 2,
            bottom: area.bottom,
        };
        let outside = image.count(Some(margin), |p| is_any(p, &PLACED));
        assert_eq!(
            outside > 0,
            reaches_out,
            "{boundary}: {outside} shape pixels past x = 0"
        );
        let line = PixelBox {
            left: edge - 1,
            top: area.top,
            right: edge + 2,
            bottom: area.bottom,
        };
        let black = image.count(Some(line), |p| near(p, (0, 0, 0), 30));
        assert!(
            black as i32 > (area.bottom - area.top) / 2,
            "{boundary}: the box's edge"
        );
    }
}

#[test]
fn a_window_of_a_larger_packing_scales_up() {
    let dir = scratch("window");
    run_into(&dir, &["--world", "24", "--added", "2048"]);
    let mut args = draw_args(&dir);
    let whole = draw::draw(&args).unwrap();
    args.window = Some([0.0, 0.0, 6.0, 6.0]);
    args.out = Some(dir.join("window"));
    args.cells = true;
    let window = draw::draw(&args).unwrap();
    let (whole, window) = (
        png_of(&whole, "packing.png"),
        png_of(&window, "packing.png"),
    );
    let (a, b) = (whole.data_area.unwrap(), window.data_area.unwrap());
    // same pixels for a quarter of the side: disks four times as large, density still right
    assert_eq!(a.right - a.left, b.right - b.left);
    let image = Image::read(&window.path);
    let shapes = image.count(Some(b), |p| is_any(p, &PLACED) || is_any(p, &IMAGE)) as f64;
    let covered = shapes / ((b.right - b.left) * (b.bottom - b.top)) as f64;
    let density = density_of(&dir);
    assert!(
        (covered - density).abs() < 0.12,
        "window covers {covered:.3}, density {density:.3}"
    );
    let cells = image.count(Some(b), |p| near(p, (70, 110, 230), 20));
    assert!(cells > 100, "cell lines drawn ({cells} pixels)");
}

#[test]
fn snapshots_record_every_iteration_and_draw_its_stages() {
    let dir = scratch("snapshots");
    run_into(&dir, &["--world", "8", "--added", "512", "--snapshots"]);
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("results.json")).unwrap()).unwrap();
    let iterations = json["runs"][0]["iterations"].as_array().unwrap().len() as u64;
    let figures = json["runs"][0]["summary"]["fig_num"].as_u64().unwrap();
    let mut placed = 0;
    for i in 0..iterations {
        let s = snapshot::read_snapshot(&snapshot::snapshot_path(&dir.join("snapshots"), i))
            .expect("snapshot");
        assert_eq!(s.iteration, i);
        assert_eq!(s.first_new, placed);
        assert!(
            s.generated_positions,
            "stage A regenerated the candidates B overwrote (iteration {i})"
        );
        assert!(
            s.candidates.iter().all(|c| c[0] >= 0.0 && c[1] >= 0.0),
            "every candidate has its position"
        );
        placed += s.placed().count() as u64;
        assert_eq!(s.fig_num, placed);
        assert_eq!(s.fate.len(), 512);
    }
    assert_eq!(placed, figures, "the placed candidates are the packing");
    let last = snapshot::read_snapshot(&snapshot::snapshot_path(
        &dir.join("snapshots"),
        iterations - 1,
    ))
    .unwrap();
    assert!(last.voxels.is_empty(), "saturated: no voxel left");

    let mut args = draw_args(&dir);
    args.iteration = Some(1);
    args.cells = true;
    let written = draw::draw(&args).expect("draw --iteration");
    assert_eq!(
        written.len(),
        16,
        "six stages, the candidates and the montage, PNG and SVG"
    );
    let blue = |name: &str| {
        let w = png_of(&written, name);
        Image::read(&w.path).count(w.data_area, |p| is_any(p, &NEW))
    };
    let (generated, survivors, placed_now) = (
        blue("iteration_00001_2_generated.png"),
        blue("iteration_00001_3_rejected_existing.png"),
        blue("iteration_00001_4_rejected_new.png"),
    );
    assert_eq!(
        blue("iteration_00001_1_before.png"),
        0,
        "no new figures before stage A"
    );
    assert!(
        generated > survivors && survivors >= placed_now && placed_now > 0,
        "{generated} > {survivors} >= {placed_now} > 0"
    );
    let grey = |name: &str| {
        let w = png_of(&written, name);
        Image::read(&w.path).count(w.data_area, |(r, g, b)| {
            r == g && g == b && r > 60 && r < 235
        })
    };
    assert!(
        grey("iteration_00001_1_before.png") > 500,
        "the voxels are drawn"
    );
    let montage = Image::read(&png_of(&written, "iteration_00001_stages.png").path);
    assert!(montage.width >= 1000 && montage.distinct_colours() > 20);

    // past the last iteration: said as such (issue 26: it blamed a missing snapshot)
    let mut past = draw_args(&dir);
    past.iteration = Some(iterations + 5);
    let error = draw::draw(&past).unwrap_err().to_string();
    assert!(error.contains("past the last iteration"), "{error}");
    // a snapshot missing within the run: named, with the flag that makes them
    let snapshots = dir.join("snapshots");
    std::fs::remove_file(snapshot::snapshot_path(&snapshots, 0)).unwrap();
    let mut missing = draw_args(&dir);
    missing.iteration = Some(1);
    let error = draw::draw(&missing).unwrap_err().to_string();
    assert!(
        error.contains("iteration_") && error.contains("--snapshots"),
        "{error}"
    );
}

#[test]
fn plot_draws_the_iteration_chart_and_the_kinetics() {
    let dir = scratch("plot");
    run_into(&dir, &["--world", "20", "--added", "1024"]);
    let args = PlotRequest {
        input: dir.clone(),
        run: 0,
        out: None,
        width: 800,
        format: vec![Format::Png],
    };
    let (written, notes) = plot::plot(&args).expect("plot");
    assert!(notes.is_empty(), "{notes:?}");
    let iterations = png_of(&written, "iterations.png");
    let image = Image::read(&iterations.path);
    assert_eq!((image.width, image.height), (800, 500));
    // stage E's purple bars and the voxel line's near-black
    assert!(
        image.count(iterations.data_area, |p| near(p, (148, 103, 189), 6)) > 200,
        "stage E bars"
    );
    assert!(
        image.count(iterations.data_area, |p| near(p, (20, 20, 20), 10)) > 100,
        "the voxel line"
    );
    let density = png_of(&written, "density.png");
    let image = Image::read(&density.path);
    assert!(
        image.count(density.data_area, |p| near(p, (31, 119, 180), 10)) > 300,
        "the kinetics curve"
    );
}

#[test]
fn a_results_json_in_the_thesis_schema_is_valid_input() {
    let inputs = compare::load_inputs(&[fixture()]).expect("the thesis schema reads");
    let runs = &inputs[0].runs;
    assert_eq!(runs.len(), 2);
    assert_eq!(runs[0].cells(), [25, 25]);
    assert_eq!(runs[1].record.iterations.len(), 2);
    assert!(
        (runs[0].stages[2] - (0.0710 + 0.0402 + 0.0121)).abs() < 1e-12,
        "reject vs new summed"
    );
    assert_eq!(
        runs[0].record.summary.saturated, None,
        "the thesis's files do not say"
    );
    assert_eq!(runs[0].times(), None, "nor have they a dimensionless time");
    assert!(inputs[0].notes.is_empty(), "{:?}", inputs[0].notes);

    // plot: the iteration chart, and a note that there is no dimensionless time
    let out = scratch("thesis-plot");
    let args = PlotRequest {
        input: fixture(),
        run: 1,
        out: Some(out.clone()),
        width: 600,
        format: vec![Format::Png],
    };
    let (written, notes) = plot::plot(&args).expect("plot of a thesis file");
    assert_eq!(written.len(), 1);
    assert!(
        notes.iter().any(|n| n.contains("dimensionless time")),
        "{notes:?}"
    );
    assert!(Image::read(&written[0].path).distinct_colours() > 10);
}

#[test]
fn compare_tabulates_ours_against_the_thesis_and_redraws_figures_4_7_to_4_9() {
    let dir = scratch("compare");
    run_into(
        &dir,
        &["--world", "25", "--added", "1024", "--threshold", "0.98"],
    );
    let plot = dir.join("compare.png");
    let sizes = dir.join("sizes.csv");
    std::fs::write(&sizes, "25,0.37\n50,1.25\n75,2.67\n").unwrap();
    let args = CompareRequest {
        inputs: vec![dir.join("results.json"), fixture()],
        plot: Some(plot.clone()),
        series: vec![format!("thesis GPU={}", sizes.display())],
        stages: vec![],
        width: 700,
    };
    let (table, written) = compare::compare(&args).expect("compare");
    assert!(table.contains("25x25 cells, K = 1024, T = 0.98"), "{table}");
    assert!(
        table.contains("50x50 cells, K = 2048"),
        "the fixture's second configuration:\n{table}"
    );
    let block = table.split("== ").nth(1).unwrap();
    assert!(block.contains("B/A"), "a ratio column:\n{block}");
    let saturated = block.lines().find(|l| l.starts_with("saturated")).unwrap();
    assert!(
        saturated.contains("1/1") && saturated.contains('-'),
        "{saturated}"
    );
    let theta = block.lines().find(|l| l.starts_with("theta")).unwrap();
    let ours = results::read_results(&dir.join("results.json")).unwrap();
    let mean = Statistics::of(&[ours.runs[0].summary.density])
        .unwrap()
        .mean;
    assert!(
        theta.contains(&format!("{mean:.6}")) && theta.trim_end().ends_with('-'),
        "one saturated packing: its density; the thesis's files have no saturated flag: {theta}"
    );
    let density = block.lines().find(|l| l.starts_with("density")).unwrap();
    let ratio: f64 = density.split_whitespace().last().unwrap().parse().unwrap();
    assert!(
        (ratio - 1.0).abs() < 0.03,
        "both are saturated dimer packings: {density}"
    );
    assert_eq!(written.len(), 2);
    let time = Image::read(&written[0].path);
    // three lines: ours (blue), the fixture (red), the CSV (green)
    for colour in [(31, 119, 180), (214, 39, 40), (44, 160, 44)] {
        assert!(
            time.count(written[0].data_area, |p| near(p, colour, 8)) > 30,
            "{colour:?} line"
        );
    }
    assert_eq!(written[1].path, dir.join("compare_stages.png"));
    let stages = Image::read(&written[1].path);
    assert!(
        stages.count(None, |p| near(p, (148, 103, 189), 4)) > 1000,
        "stage E bars"
    );
}

#[test]
fn bad_input_is_an_error_naming_the_file_with_exit_code_2() {
    let missing = polyrsa(&["draw", "/nonexistent/polyrsa-run"]);
    assert_eq!(missing.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&missing.stderr).contains("/nonexistent/polyrsa-run"));

    let dir = scratch("bad");
    std::fs::create_dir_all(&dir).unwrap();
    let not_json = dir.join("results.json");
    std::fs::write(&not_json, "{\"runs\": [ {\"configuration\": 3").unwrap();
    for command in [
        vec!["compare", not_json.to_str().unwrap()],
        vec!["plot", not_json.to_str().unwrap()],
    ] {
        let output = polyrsa(&command);
        assert_eq!(output.status.code(), Some(2), "{command:?}");
        assert!(
            String::from_utf8_lossy(&output.stderr).contains(not_json.to_str().unwrap()),
            "{command:?}"
        );
    }
    let no_summary = dir.join("no_summary.json");
    let mut json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(fixture()).unwrap()).unwrap();
    json["runs"][1].as_object_mut().unwrap().remove("summary");
    std::fs::write(&no_summary, json.to_string()).unwrap();
    let output = polyrsa(&["compare", no_summary.to_str().unwrap()]);
    assert_eq!(output.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&output.stderr).contains("runs[1].summary: missing"));

    let bad_plot = polyrsa(&[
        "compare",
        fixture().to_str().unwrap(),
        "--plot",
        dir.join("x.gif").to_str().unwrap(),
    ]);
    assert_eq!(bad_plot.status.code(), Some(2));
    let bad_series = polyrsa(&[
        "compare",
        fixture().to_str().unwrap(),
        "--plot",
        dir.join("x.png").to_str().unwrap(),
        "--series",
        "nolabel",
    ]);
    assert_eq!(bad_series.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad_series.stderr).contains("LABEL=FILE"));
    let bad_window = polyrsa(&["draw", dir.to_str().unwrap(), "--window", "1,2,3"]);
    assert_eq!(bad_window.status.code(), Some(2), "clap usage error");
}

#[test]
fn compare_states_theta_as_run_does_for_its_series() {
    let dir = scratch("compare-series");
    run_into(
        &dir,
        &["--world", "10", "--added", "512", "--collectors", "3"],
    );
    let args = CompareRequest {
        inputs: vec![dir.clone()],
        plot: None,
        series: vec![],
        stages: vec![],
        width: 700,
    };
    let (table, _) = compare::compare(&args).expect("compare");
    let series = results::read_results(&dir.join("results.json"))
        .unwrap()
        .series
        .expect("run writes its series summary");
    let theta = series.theta.expect("saturated packings");
    let row = table.lines().find(|l| l.starts_with("theta")).unwrap();
    assert!(
        row.contains(&format!("{:.6} +- {:.6}", theta.mean, theta.se.unwrap())),
        "compare and run state the same theta:\n{table}\n{series:?}"
    );
}

/// The thesis code's own results.json (jakubwida/MasterThesis Code/Data/results.json) writes
/// `version` as a number and, in its older files, no `summary.total_time`.
#[test]
fn a_thesis_code_file_with_a_numeric_version_and_no_total_time_reads() {
    let mut json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(fixture()).unwrap()).unwrap();
    for run in json["runs"].as_array_mut().unwrap() {
        run["configuration"]["version"] = serde_json::json!(1.0);
    }
    json["runs"][0]["summary"]
        .as_object_mut()
        .unwrap()
        .remove("total_time");
    let dir = scratch("thesis-gaps");
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("results.json");
    std::fs::write(&file, json.to_string()).unwrap();
    let inputs = compare::load_inputs(&[file]).expect("the thesis code's file reads");
    let runs = &inputs[0].runs;
    assert_eq!(runs[0].record.configuration.version, "1.0");
    let total = runs[0].record.summary.total_time;
    assert!(
        (total - (0.0901 + 0.1081 + 0.1101)).abs() < 1e-12,
        "the iterations' times stand in: {total}"
    );
    assert_eq!(runs[1].record.summary.total_time, 1.2540);
    assert!(
        inputs[0].notes.len() == 1
            && inputs[0].notes[0].contains("summary.total_time missing from 1 of 2 runs"),
        "{:?}",
        inputs[0].notes
    );
    let (table, _) = compare::compare(&CompareRequest {
        inputs: vec![dir.to_path_buf()],
        plot: None,
        series: vec![],
        stages: vec![],
        width: 700,
    })
    .unwrap();
    assert!(
        table.contains("note: ") && table.contains("total_time"),
        "{table}"
    );
}

#[test]
fn a_file_that_does_not_fit_the_schema_is_an_error_naming_the_key() {
    let dir = scratch("schema-errors");
    std::fs::create_dir_all(&dir).unwrap();
    let fixture: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(fixture()).unwrap()).unwrap();
    // each: a name, what spoils the fixture, the start of the error after the file name
    type Spoil = fn(&mut serde_json::Value);
    let cases: [(&str, Spoil, &str); 6] = [
        (
            "wrong type",
            |j| j["runs"][0]["configuration"]["cell_size"] = "one".into(),
            "runs[0].configuration.cell_size: invalid type: string \"one\"",
        ),
        (
            "missing, nested",
            |j| {
                j["runs"][1]["iterations"][1]["timers"]
                    .as_object_mut()
                    .unwrap()
                    .remove("generation");
            },
            "runs[1].iterations[1].timers.generation: missing",
        ),
        (
            "short pair",
            |j| j["runs"][0]["configuration"]["fig_positions"][1] = serde_json::json!([0.1]),
            "runs[0].configuration.fig_positions[1]: invalid length 1",
        ),
        (
            "long pair",
            |j| {
                j["runs"][0]["configuration"]["fig_positions"][0] =
                    serde_json::json!([0.1, 0.0, 0.0])
            },
            "runs[0].configuration.fig_positions[0]: invalid length 3",
        ),
        (
            "missing summary key",
            |j| {
                j["runs"][1]["summary"]
                    .as_object_mut()
                    .unwrap()
                    .remove("density");
            },
            "runs[1].summary.density: missing",
        ),
        (
            "radii and positions",
            |j| j["runs"][0]["configuration"]["fig_radiuses"] = serde_json::json!([0.3]),
            "runs[0].configuration.fig_positions: must have one [x, y] per radius",
        ),
    ];
    for (name, spoil, expected) in cases {
        let mut json = fixture.clone();
        spoil(&mut json);
        let file = dir.join(format!("{}.json", name.replace(' ', "_")));
        std::fs::write(&file, json.to_string()).unwrap();
        let error = match compare::load(&file) {
            Ok(_) => panic!("{name}: read"),
            Err(e) => e.to_string(),
        };
        assert!(
            error.starts_with(&format!("{}: {expected}", file.display())),
            "{name}: {error}"
        );
    }
}

#[test]
fn log_axis_ticks_are_short_distinct_and_sparse() {
    // `compare --plot` on times of 0.1-2 s (its axis runs from half the least to twice the most)
    assert_eq!(
        Ticks::log(0.1, 2.0, 10).labels,
        ["0.1", "0.2", "0.5", "1", "2"]
    );
    for (low, high) in [
        (0.1, 2.0),
        (0.05, 4.0),
        (0.8, 3e5),
        (1e-7, 1e12),
        (0.3, 0.45),
        (2.0, 3.0),
        (0.011, 0.013),
    ] {
        let ticks = Ticks::log(low, high, 10);
        let at = format!("{low}..{high}: {ticks:?}");
        assert!((2..=10).contains(&ticks.values.len()), "{at}");
        assert!(ticks.values.iter().all(|&v| v >= low && v <= high), "{at}");
        for (i, label) in ticks.labels.iter().enumerate() {
            assert!(!label.is_empty() && label.len() <= 6, "{at}");
            assert!(!ticks.labels[..i].contains(label), "{at}");
            let value: f64 = label.parse().unwrap();
            assert!((value / ticks.values[i] - 1.0).abs() < 1e-9, "{at}");
        }
        // light lines: between the labels, at most the 1..9 of each decade
        let decades = (high / low).log10().ceil().max(1.0);
        assert!(ticks.light.len() as f64 <= 9.0 * decades, "{at}");
        assert!(
            ticks.light.iter().all(|v| !ticks.values.contains(v)),
            "{at}"
        );
    }
    assert_eq!(tick_label(7.0 * 0.1), "0.7");
    assert_eq!(tick_label(0.1 + 0.2), "0.3");
    assert_eq!(tick_label(50.0), "50");
    assert_eq!(tick_label(2.5e-7), "2.5e-7");
    assert_eq!(tick_labels(&[1.0, 1.0 + f64::EPSILON, 2.0]), ["1", "", "2"]);
    assert_eq!(
        tick_labels(&[0.01, 1.0, 100.0, 1e4, 1e6]),
        ["1e-2", "1", "1e2", "1e4", "1e6"],
        "one axis, one notation"
    );
    assert_eq!(
        Ticks::linear(0.0, 1.0, 6).labels,
        ["0", "0.2", "0.4", "0.6", "0.8", "1"]
    );
}

/// plotters 0.3.7 draws each glyph without its left side bearing ("figur es", "1 02" in every
/// PNG); the font `register_font` gives it puts the bearings back.
#[test]
fn png_text_keeps_the_gaps_between_letters() {
    use plotters::prelude::{BitMapBackend, IntoDrawingArea, IntoFont, Text, BLACK};
    polyrsa::pictures::register_font();
    let (width, height) = (420u32, 320u32);
    let mut rgb = vec![255u8; (width * height * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (width, height)).into_drawing_area();
        let style = ("sans-serif", 200.0).into_font().color(&BLACK);
        root.draw(&Text::new("1T", (20, 150), style)).unwrap();
        root.present().unwrap();
    }
    let inked: Vec<bool> = (0..width)
        .map(|x| (0..height).any(|y| rgb[((y * width + x) * 3) as usize] < 128))
        .collect();
    let first_end = inked.iter().position(|&i| i).unwrap()
        + inked
            .iter()
            .skip_while(|&&i| !i)
            .take_while(|&&i| i)
            .count();
    let gap = inked[first_end..].iter().take_while(|&&i| !i).count() as f64;
    // DejaVu Sans at 200 px (ascent to descent, 2384 font units): "1" ends 189 units before its
    // advance and "T" begins 6 before its pen, 183 units or 15.4 px apart; without the bearings
    // "T" would start where "1"'s ink would have without its 225: 414 units, 34.7 px
    assert!((gap - 15.4).abs() <= 2.0, "gap between 1 and T: {gap} px");
}

/// Issue 26, item 18: disks narrower than a pixel are drawn one pixel each, not as circles of
/// radius 1 (three pixels wide): fibrinogen's picture was a solid red square.
#[test]
fn disks_under_a_pixel_cover_about_the_density() {
    let dir = scratch("fibrinogen-pixels");
    run_into(&dir, &["--shape", "fibrinogen", "--world", "16"]);
    let density = density_of(&dir);
    let mut args = draw_args(&dir);
    args.width = 400;
    args.format = vec![Format::Png];
    let written = draw::draw(&args).expect("draw");
    let png = png_of(&written, "packing.png");
    let image = Image::read(&png.path);
    let area = png.data_area.expect("a data area");
    let total = ((area.right - area.left) * (area.bottom - area.top)) as f64;
    // ink: how far a pixel is from white, 1 for the shape colours (their darkest channel is
    // about 40 of 255), so a translucent pixel counts as the fraction it is
    let mut ink = 0.0;
    for y in area.top..area.bottom {
        for x in area.left..area.right {
            let p = image.pixel(x, y);
            let darkest = p.0.min(p.1).min(p.2) as f64;
            ink += ((255.0 - darkest) / 214.0).min(1.0);
        }
    }
    let covered = ink / total;
    // the old 3-pixel dots covered 0.86 of this picture, for a density of 0.30
    assert!(
        (covered - density).abs() < 0.1,
        "shape ink covers {covered:.3} of the picture, density {density:.3}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue 26, item 18: with --bounding-circles and a window, the circles at the window's edge
/// do not spill into the legend beside it.
#[test]
fn nothing_of_the_window_lands_in_the_legend() {
    let dir = scratch("window-legend");
    run_into(&dir, &["--world", "20"]);
    let mut args = draw_args(&dir);
    args.bounding_circles = true;
    args.window = Some([2.0, 2.0, 6.0, 6.0]);
    args.format = vec![Format::Png];
    let written = draw::draw(&args).expect("draw");
    let png = png_of(&written, "packing.png");
    let image = Image::read(&png.path);
    let area = png.data_area.expect("a data area");
    // right of the data area and its margin: the legend, whose swatches are two 7-pixel disks
    let legend = PixelBox {
        left: area.right + 25,
        top: 0,
        right: image.width as i32,
        bottom: image.height as i32,
    };
    let coloured = image.count(Some(legend), |p| is_any(p, &PLACED) || is_any(p, &IMAGE));
    assert!(coloured < 2 * 200, "{coloured} shape pixels in the legend");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue 26, items 18 and 19: plot draws every packing of a series (beyond eight in grey,
/// named in the legend), rounds T in its title, numbers iterations from 0, and says why stage
/// D has no time in the device pipeline.
#[test]
fn plot_draws_every_packing_and_says_what_it_shows() {
    let dir = scratch("plot-ten");
    run_into(&dir, &["--world", "12", "--collectors", "10"]);
    // T as `auto` chooses it for some K: many digits
    let path = dir.join("results.json");
    let mut json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    json["runs"][0]["configuration"]["voxel_removal_treshold"] = 0.9552786404500042.into();
    std::fs::write(&path, serde_json::to_string(&json).unwrap()).unwrap();
    let (written, _) = plot::plot(&PlotRequest {
        input: dir.clone(),
        format: vec![Format::Svg],
        ..Default::default()
    })
    .expect("plot");
    let density = std::fs::read_to_string(png_of(&written, "density.svg").path).unwrap();
    assert!(
        density.contains("the other 2 (seed 8 to seed 9)"),
        "the legend names the packings drawn in grey"
    );
    let iterations = std::fs::read_to_string(png_of(&written, "iterations.svg").path).unwrap();
    assert!(
        iterations.contains("T = 0.955279") && !iterations.contains("0.9552786404500042"),
        "T is rounded in the title"
    );
    assert!(iterations.contains("numbered from 0"));
    assert!(iterations.contains("fused into"));
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue 26, item 18: analyze's legends sit below their charts, not on the data (they hid
/// theta(t)'s plateau and the angles' bars): no legend text inside the data area.
#[test]
fn analysis_legends_stay_off_the_data() {
    let dir = scratch("analysis-legend");
    run_into(
        &dir,
        &["--shape", "dimer_x05", "--world", "15", "--collectors", "2"],
    );
    let output = polyrsa(&["analyze", dir.to_str().unwrap(), "--format", "png"]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    for name in ["theta_t.png", "angles.png"] {
        let path = dir.join("analysis").join(name);
        let image = Image::read(&path);
        // the data area is left of the right margin and above the axis labels; text is the
        // only near-black there
        let inner = PixelBox {
            left: 90,
            top: 45,
            right: image.width as i32 - 20,
            bottom: image.height as i32 - 110,
        };
        let dark = image.count(Some(inner), |p| p.0 < 70 && p.1 < 70 && p.2 < 70);
        assert_eq!(dark, 0, "{name}: {dark} text pixels on the data");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
