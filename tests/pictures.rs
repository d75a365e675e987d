//! Pictures (issue 4): `draw`, `run --snapshots`, `plot`, `compare`. PNGs are decoded and their
//! colours counted: the shape colour must cover about the packing's density, the stages must
//! differ as the algorithm says, and every chart must have drawn its bars and lines.

mod common;
use common::{polyrsa, run_into, scratch};

use std::path::{Path, PathBuf};

use polyrsa::pictures::compare::{self, CompareArgs};
use polyrsa::pictures::draw::{self, DrawArgs};
use polyrsa::pictures::plot::{self, PlotArgs};
use polyrsa::pictures::snapshot;
use polyrsa::pictures::{Format, PixelBox, Written};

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

fn draw_args(dir: &Path) -> DrawArgs {
    DrawArgs {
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

    let mut missing = draw_args(&dir);
    missing.iteration = Some(iterations + 5);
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
    let args = PlotArgs {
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
    assert_eq!(runs[0].cells, [25, 25]);
    assert_eq!(runs[1].iterations.len(), 2);
    assert!(
        (runs[0].stages[2] - (0.0710 + 0.0402 + 0.0121)).abs() < 1e-12,
        "reject vs new summed"
    );
    assert_eq!(runs[0].saturated, None, "the thesis's files do not say");

    // plot: the iteration chart, and a note that there is no dimensionless time
    let out = scratch("thesis-plot");
    let args = PlotArgs {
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
    let args = CompareArgs {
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
