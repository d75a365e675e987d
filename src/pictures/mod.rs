//! Pictures of packings and of runs (issue 4): `draw` renders a packing or the stages of one
//! iteration (the thesis's figures 2.2 and 3.2-3.7), `snapshot` records each iteration's state
//! for it, `plot` redraws figure 4.3 and the kinetics from results.json, and `compare` tabulates
//! runs side by side and redraws figures 4.7-4.9. Everything is drawn with plotters, to PNG and
//! SVG alike; text uses a subset of DejaVu Sans shipped in `fonts/`, so no system font library
//! is needed to build or to run.

pub mod analysis;
pub mod compare;
pub mod draw;
pub mod plot;
pub mod scale;
pub mod snapshot;

use std::path::{Path, PathBuf};
use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;

use crate::error::{Cause, Error, Result};

/// DejaVu Sans cut to Latin-1, Greek and a few symbols (licence in fonts/LICENSE-DejaVu.txt).
static FONT: &[u8] = include_bytes!("fonts/DejaVuSans-subset.ttf");

/// Registers the shipped font for every family and style plotters' ab_glyph text may ask for
/// (it needs each registered before use).
///
/// plotters 0.3.7 draws every glyph's outline from the pen position and drops the glyph's left
/// side bearing (`draw` in plotters' src/style/font/ab_glyph.rs adds `px_bounds().min.y` to each
/// pixel but never `min.x`), so in a PNG each letter sits left by its own bearing and the gaps
/// between letters come out uneven: "figur es", "1 02". Where plotters does that (a glyph is
/// drawn once to see), the font registered carries a kern table that puts the bearings back
/// (`with_bearing_kerns`). The SVGs are unaffected: their text is drawn by the viewer.
pub fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        let font: &'static [u8] = match drops_bearings().then(|| with_bearing_kerns(FONT)) {
            Some(Some(fixed)) => Box::leak(fixed.into_boxed_slice()),
            _ => FONT,
        };
        for style in [
            FontStyle::Normal,
            FontStyle::Bold,
            FontStyle::Italic,
            FontStyle::Oblique,
        ] {
            for family in ["sans-serif", "serif", "monospace"] {
                let registered = plotters::style::register_font(family, style, font);
                assert!(registered.is_ok(), "the shipped font parses");
            }
        }
    });
}

/// Does plotters draw a glyph's ink from the pen position, without its left side bearing? "1"
/// is drawn 120 px high with the plain font: its bearing is 225/2048 em in DejaVu Sans, so its
/// ink starts 13 px right of the pen where the bearing is kept and at the pen where it is not.
fn drops_bearings() -> bool {
    const PROBE: &str = "polyrsa bearing probe";
    const PEN: i32 = 20;
    if plotters::style::register_font(PROBE, FontStyle::Normal, FONT).is_err() {
        return false;
    }
    let (width, height) = (160u32, 160u32);
    let mut pixels = vec![255u8; (width * height * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut pixels, (width, height)).into_drawing_area();
        let style = (PROBE, 120.0).into_font().color(&BLACK);
        if root.draw(&Text::new("1", (PEN, 10), style)).is_err() || root.present().is_err() {
            return false;
        }
    }
    let inked = |x: u32| (0..height).any(|y| pixels[((y * width + x) * 3) as usize] < 128);
    (0..width)
        .find(|&x| inked(x))
        .is_some_and(|x| (x as i32) < PEN + 6)
}

fn be16(data: &[u8], at: usize) -> Option<u16> {
    Some(u16::from_be_bytes(data.get(at..at + 2)?.try_into().ok()?))
}

fn be32(data: &[u8], at: usize) -> Option<u32> {
    Some(u32::from_be_bytes(data.get(at..at + 4)?.try_into().ok()?))
}

/// One table of a TrueType font: its tag, checksum and bytes.
struct FontTable<'a> {
    tag: [u8; 4],
    checksum: u32,
    data: &'a [u8],
}

fn font_tables(font: &[u8]) -> Option<Vec<FontTable<'_>>> {
    (0..usize::from(be16(font, 4)?))
        .map(|i| {
            let record = 12 + 16 * i;
            let offset = be32(font, record + 8)? as usize;
            let length = be32(font, record + 12)? as usize;
            Some(FontTable {
                tag: font.get(record..record + 4)?.try_into().ok()?,
                checksum: be32(font, record + 4)?,
                data: font.get(offset..offset.checked_add(length)?)?,
            })
        })
        .collect()
}

/// Every glyph's left side bearing in font units (the hmtx table; glyphs past the last full
/// metric keep only a bearing).
fn side_bearings(tables: &[FontTable]) -> Option<Vec<i16>> {
    let table = |tag: &[u8; 4]| tables.iter().find(|t| &t.tag == tag).map(|t| t.data);
    let glyphs = usize::from(be16(table(b"maxp")?, 4)?);
    let metrics = usize::from(be16(table(b"hhea")?, 34)?);
    let hmtx = table(b"hmtx")?;
    (0..glyphs)
        .map(|g| {
            let at = if g < metrics {
                4 * g + 2
            } else {
                4 * metrics + 2 * (g - metrics)
            };
            Some(be16(hmtx, at)? as i16)
        })
        .collect()
}

/// `font` with a kern table for plotters' way of drawing ([`register_font`]). plotters adds
/// kern(previous, glyph) to the pen before each glyph, so with kern(a, b) = bearing(b) -
/// bearing(a) the sum along a string telescopes: every glyph's ink lands at its pen plus its
/// own bearing less the first glyph's, where the font puts it, the whole string moved left by
/// the first glyph's bearing (about a pixel at label sizes). The table is kern format 2, one
/// class per distinct bearing. None if the font has a kern table already or cannot be read.
fn with_bearing_kerns(font: &[u8]) -> Option<Vec<u8>> {
    let tables = font_tables(font)?;
    if tables.iter().any(|t| &t.tag == b"kern") {
        return None;
    }
    let bearings = side_bearings(&tables)?;
    let mut classes = bearings.clone();
    classes.sort_unstable();
    classes.dedup();
    let class = |bearing: i16| classes.binary_search(&bearing).unwrap_or(0);
    let glyphs = bearings.len();
    let row = 2 * classes.len();
    // offsets count from the subtable's start: its 6-byte header, the row width and three
    // offsets, the left and the right class tables, then the kern values
    let left = 14u16;
    let right = usize::from(left) + 4 + 2 * glyphs;
    let values = right + 4 + 2 * glyphs;
    let length = values + row * classes.len();
    let short = |v: usize| u16::try_from(v).ok();
    let mut kern = Vec::with_capacity(4 + length);
    let mut put = |v: u16| kern.extend_from_slice(&v.to_be_bytes());
    // version 0, one subtable: version 0, its length, format 2, horizontal
    for v in [
        0,
        1,
        0,
        short(length)?,
        0x0201,
        short(row)?,
        left,
        short(right)?,
    ] {
        put(v);
    }
    put(short(values)?);
    put(0);
    put(short(glyphs)?);
    for &b in &bearings {
        put(short(values + class(b) * row)?);
    }
    put(0);
    put(short(glyphs)?);
    for &b in &bearings {
        put(short(class(b) * 2)?);
    }
    for &a in &classes {
        for &b in &classes {
            put(i16::try_from(i32::from(b) - i32::from(a)).ok()? as u16);
        }
    }
    let checksum = kern
        .chunks(4)
        .map(|c| {
            let mut word = [0u8; 4];
            word[..c.len()].copy_from_slice(c);
            u32::from_be_bytes(word)
        })
        .fold(0u32, u32::wrapping_add);
    let mut all = tables;
    all.push(FontTable {
        tag: *b"kern",
        checksum,
        data: &kern,
    });
    all.sort_by_key(|t| t.tag);
    Some(assemble_font(font.get(..4)?, &all))
}

/// A TrueType file of `tables` (sorted by tag), each at a 4-byte boundary.
fn assemble_font(version: &[u8], tables: &[FontTable]) -> Vec<u8> {
    let count = tables.len();
    let power = 1usize << count.ilog2();
    let mut out = version.to_vec();
    for v in [
        count,
        16 * power,
        power.ilog2() as usize,
        16 * (count - power),
    ] {
        out.extend_from_slice(&(v as u16).to_be_bytes());
    }
    let mut offset = 12 + 16 * count;
    for t in tables {
        out.extend_from_slice(&t.tag);
        out.extend_from_slice(&t.checksum.to_be_bytes());
        out.extend_from_slice(&(offset as u32).to_be_bytes());
        out.extend_from_slice(&(t.data.len() as u32).to_be_bytes());
        offset += t.data.len().next_multiple_of(4);
    }
    for t in tables {
        out.extend_from_slice(t.data);
        out.resize(out.len().next_multiple_of(4), 0);
    }
    out
}

/// The file formats a picture is written in.
/// (The command line names them png and svg: polyrsa::cli implements clap's ValueEnum for it.)
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    Png,
    Svg,
}

impl Format {
    pub fn extension(self) -> &'static str {
        match self {
            Format::Png => "png",
            Format::Svg => "svg",
        }
    }

    /// The format a path's extension names, if any.
    pub fn of(path: &Path) -> Option<Format> {
        match path.extension()?.to_str()?.to_ascii_lowercase().as_str() {
            "png" => Some(Format::Png),
            "svg" => Some(Format::Svg),
            _ => None,
        }
    }
}

/// Where a picture's data area landed, in pixels of the written image: tests count the
/// colours inside it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PixelBox {
    pub left: i32,
    pub top: i32,
    pub right: i32,
    pub bottom: i32,
}

/// What a picture drawing returns: the data area of its main panel, if it has one.
pub(crate) type DrawResult<DB> =
    std::result::Result<Option<PixelBox>, DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

/// A picture that can be drawn on any plotters back end (one drawing code for PNG and SVG).
pub(crate) trait Picture {
    fn size(&self) -> (u32, u32);
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB>;
}

/// A written picture file.
#[derive(Clone, Debug)]
pub struct Written {
    pub path: PathBuf,
    pub size: (u32, u32),
    /// the main panel's data area in image pixels (for the pixel-count tests)
    pub data_area: Option<PixelBox>,
}

/// Creates `dir` and proves it writable: an output folder that cannot be written is bad input.
pub(crate) fn prepare_dir(dir: &Path) -> Result<()> {
    crate::series::prepare_folder(dir).map_err(|e| {
        Error::Input(format!(
            "{}: cannot write pictures there: {e}",
            dir.display()
        ))
    })
}

/// Writes `picture` to `path` in `format`.
pub(crate) fn save(picture: &impl Picture, path: &Path, format: Format) -> Result<Written> {
    register_font();
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        prepare_dir(parent)?;
    }
    let size = picture.size();
    let what = || format!("could not draw {}", path.display());
    let fail = |source: Cause| Error::Draw {
        what: what(),
        source,
    };
    // drawn under a temporary name (same folder, same extension: plotters picks the encoder by
    // it) and renamed, so an interrupted draw never leaves a truncated picture
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let partial = path.with_file_name(format!(".partial-{name}"));
    let drawn = draw_to(picture, &partial, format, size, &fail).and_then(|area| {
        std::fs::rename(&partial, path)
            .map(|()| area)
            .map_err(|e| Error::io(what(), e))
    });
    if drawn.is_err() {
        let _ = std::fs::remove_file(&partial);
    }
    Ok(Written {
        path: path.to_path_buf(),
        size,
        data_area: drawn?,
    })
}

fn draw_to(
    picture: &impl Picture,
    path: &Path,
    format: Format,
    size: (u32, u32),
    fail: &dyn Fn(Cause) -> Error,
) -> Result<Option<PixelBox>> {
    match format {
        Format::Png => draw_on(picture, BitMapBackend::new(path, size), fail),
        Format::Svg => draw_on(picture, SVGBackend::new(path, size), fail),
    }
}

/// Draws `picture` on a white `backend` and finishes the file: the one drawing code of every
/// format.
fn draw_on<DB: DrawingBackend>(
    picture: &impl Picture,
    backend: DB,
    fail: &dyn Fn(Cause) -> Error,
) -> Result<Option<PixelBox>>
where
    DB::ErrorType: 'static,
{
    let root = backend.into_drawing_area();
    root.fill(&WHITE).map_err(|e| fail(Box::new(e)))?;
    let area = picture.draw(&root).map_err(|e| fail(Box::new(e)))?;
    root.present().map_err(|e| fail(Box::new(e)))?;
    Ok(area)
}

/// Writes `picture` as `stem.png` and/or `stem.svg`.
pub(crate) fn save_all(
    picture: &impl Picture,
    stem: &Path,
    formats: &[Format],
) -> Result<Vec<Written>> {
    formats
        .iter()
        .map(|&format| {
            let mut path = stem.as_os_str().to_owned();
            path.push(".");
            path.push(format.extension());
            save(picture, Path::new(&path), format)
        })
        .collect()
}

/// The pixel rectangle of a chart's data area, relative to the root it was drawn on.
pub(crate) fn pixel_box<DB: DrawingBackend, CT: plotters::coord::CoordTranslate>(
    area: &DrawingArea<DB, CT>,
) -> PixelBox {
    let (x, y) = area.get_pixel_range();
    PixelBox {
        left: x.start,
        top: y.start,
        right: x.end,
        bottom: y.end,
    }
}

/// Names a drawn series in the chart's legend box, beside a short line of its colour.
pub(crate) fn legend_line<DB: DrawingBackend>(
    series: &mut plotters::chart::SeriesAnno<DB>,
    label: &str,
    colour: RGBColor,
) {
    series
        .label(label)
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2)));
}

/// Draws the legend box of the series named so far (by [`legend_line`]) at `position`, in the
/// style every chart shares.
pub(crate) fn draw_legend_box<'a, DB: DrawingBackend + 'a, CT: plotters::coord::CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    position: SeriesLabelPosition,
) -> std::result::Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    chart
        .configure_series_labels()
        .position(position)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.4))
        .label_font(("sans-serif", 13))
        .draw()
}

/// Reads a file whose content the user named, with an error that names it.
pub(crate) fn read_input(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|e| Error::Input(format!("{}: {e}", path.display())))
}

/// Colours shared by the pictures, after the thesis's figures 3.2-3.7.
pub(crate) mod colour {
    use plotters::style::RGBColor;

    /// The palette the scenes and charts draw from: matplotlib's "tab10", as in the thesis.
    pub const BLUE: RGBColor = RGBColor(31, 119, 180);
    pub const ORANGE: RGBColor = RGBColor(255, 127, 14);
    pub const GREEN: RGBColor = RGBColor(44, 160, 44);
    pub const RED: RGBColor = RGBColor(214, 39, 40);
    pub const PURPLE: RGBColor = RGBColor(148, 103, 189);
    pub const BROWN: RGBColor = RGBColor(140, 86, 75);
    pub const PINK: RGBColor = RGBColor(227, 119, 194);
    pub const GREY: RGBColor = RGBColor(127, 127, 127);

    /// placed figures
    pub const PLACED: RGBColor = RED;
    pub const PLACED_EDGE: RGBColor = RGBColor(120, 10, 10);
    /// periodic images of placed figures
    pub const IMAGE: RGBColor = GREEN;
    pub const IMAGE_EDGE: RGBColor = RGBColor(10, 90, 10);
    /// this iteration's new figures / candidates
    pub const NEW: RGBColor = BLUE;
    pub const NEW_EDGE: RGBColor = RGBColor(8, 48, 107);
    /// candidates rejected against the existing figures (stage B)
    pub const REJECTED_EXISTING: RGBColor = RGBColor(150, 150, 150);
    /// candidates rejected against other new ones (stage C)
    pub const REJECTED_NEW: RGBColor = ORANGE;
    /// neighbour-grid cells
    pub const CELL: RGBColor = RGBColor(70, 110, 230);
    /// voxels (drawn translucent)
    pub const VOXEL: RGBColor = RGBColor(90, 90, 90);

    /// Stage colours of the timing charts, in results.json's timer order.
    pub const STAGES: [RGBColor; 6] = [BLUE, ORANGE, GREEN, RED, PURPLE, RGBColor(160, 160, 160)];
}

/// Names of the stages, in results.json's timer order, and "other" (the iteration's time not in
/// any stage).
pub const STAGE_NAMES: [&str; 6] = [
    "A generation",
    "B reject vs existing",
    "C reject vs new",
    "D split voxels",
    "E reject voxels",
    "other",
];

/// Line colours of the charts, one per input or run, in order.
pub(crate) const LINE_COLOURS: [RGBColor; 8] = {
    use colour::*;
    [BLUE, RED, GREEN, ORANGE, PURPLE, BROWN, PINK, GREY]
};

/// Where an axis is labelled, with what, and where its light grid lines go: plotters' own choice
/// on a logarithmic axis prints values as `0.7000000000000001`, labels 1 twice (as the last
/// step of one decade and the first of the next) and, over a decade or two, draws up to 99
/// light lines per decade.
#[derive(Clone, Debug, PartialEq)]
pub struct Ticks {
    pub values: Vec<f64>,
    /// one per value; see [`tick_labels`]
    pub labels: Vec<String>,
    pub light: Vec<f64>,
}

/// `mantissa` x 10^`exponent`, as the nearest f64 to the decimal (7 x 0.1 is not 0.7).
fn decimal(mantissa: i64, exponent: i32) -> f64 {
    format!("{mantissa}e{exponent}").parse().unwrap_or(f64::NAN)
}

impl Ticks {
    /// A logarithmic axis over `low..high` (both positive) with at most `max_labels` labels (at
    /// least 2 where the axis has room): every power of ten, or every 1, 2 and 5, or every 1 to
    /// 9 times one, whichever labels most within the limit; every second or third power of ten
    /// over many decades; steps of one size (as on a linear axis) within less than a decade.
    /// Light lines mark the unlabelled 1 to 9 times the powers of ten over up to six decades, the
    /// unlabelled powers of ten beyond.
    pub fn log(low: f64, high: f64, max_labels: usize) -> Ticks {
        let (low, high) = (low.min(high), low.max(high));
        if !(low > 0.0 && high.is_finite()) {
            return Ticks::new(Vec::new(), Vec::new());
        }
        let max_labels = max_labels.max(2);
        let first = low.log10().floor() as i32 - 1;
        let last = high.log10().ceil() as i32 + 1;
        let within = |v: &f64| *v >= low * (1.0 - 1e-12) && *v <= high * (1.0 + 1e-12);
        let multiples = |mantissas: &[i64], every: i32| -> Vec<f64> {
            (first..=last)
                .filter(|e| e.rem_euclid(every) == 0)
                .flat_map(|e| mantissas.iter().map(move |&m| decimal(m, e)))
                .filter(within)
                .collect()
        };
        let all: Vec<i64> = (1..=9).collect();
        let decades = (high / low).log10();
        let light_of = |labelled: &[f64]| -> Vec<f64> {
            let mantissas: &[i64] = if decades <= 6.0 { &all } else { &[1] };
            multiples(mantissas, 1)
                .into_iter()
                .filter(|v| !labelled.contains(v))
                .collect()
        };
        for mantissas in [&all[..], &[1, 2, 5], &[1]] {
            let values = multiples(mantissas, 1);
            if (2..=max_labels).contains(&values.len()) {
                let light = if mantissas.len() == 9 {
                    Vec::new()
                } else {
                    light_of(&values)
                };
                return Ticks::new(values, light);
            }
        }
        let powers = multiples(&[1], 1);
        if powers.len() > max_labels {
            let every = powers.len().div_ceil(max_labels) as i32;
            let values = multiples(&[1], every);
            let light = light_of(&values);
            return Ticks::new(values, light);
        }
        Ticks::linear(low, high, max_labels)
    }

    /// Steps of 1, 2 or 5 times a power of ten over `low..high`, as many as fit `max_labels`.
    pub fn linear(low: f64, high: f64, max_labels: usize) -> Ticks {
        let (low, high) = (low.min(high), low.max(high));
        if !(low.is_finite() && high.is_finite()) || high <= low {
            return Ticks::new(vec![low], Vec::new());
        }
        let max_labels = max_labels.max(2) as f64;
        let mut exponent = ((high - low) / max_labels).log10().floor() as i32 - 1;
        loop {
            for mantissa in [1, 2, 5] {
                let step = decimal(mantissa, exponent);
                let first = (low / step).ceil() as i64;
                let last = (high / step).floor() as i64;
                if ((last - first + 1) as f64) <= max_labels {
                    let values = (first..=last)
                        .map(|k| decimal(k * mantissa, exponent))
                        .collect();
                    return Ticks::new(values, Vec::new());
                }
            }
            exponent += 1;
        }
    }

    fn new(values: Vec<f64>, light: Vec<f64>) -> Ticks {
        Ticks {
            labels: tick_labels(&values),
            values,
            light,
        }
    }

    /// The label of the tick at `value` (plotters hands each tick back to the formatter).
    pub fn label(&self, value: f64) -> String {
        self.values
            .iter()
            .position(|&v| v == value)
            .map_or_else(|| tick_label(value), |i| self.labels[i].clone())
    }

    /// A logarithmic plotters axis over `low..high` with these ticks.
    pub(crate) fn log_axis(
        &self,
        low: f64,
        high: f64,
    ) -> plotters::coord::combinators::WithKeyPoints<LogCoord<f64>> {
        (low..high)
            .log_scale()
            .with_key_points(self.values.clone())
            .with_light_points(self.light.clone())
    }
}

/// The shortest decimal form of `value` (to 1e-9 relative: 0.7000000000000001 is "0.7"), plain
/// from 0.001 to under 100000, else as 2.5e-7.
pub fn tick_label(value: f64) -> String {
    format_tick(value, !plain_range(value))
}

fn plain_range(value: f64) -> bool {
    value == 0.0 || (1e-3..1e5).contains(&value.abs())
}

fn format_tick(value: f64, scientific: bool) -> String {
    if value == 0.0 || !value.is_finite() {
        return if value.is_nan() {
            String::new()
        } else {
            format!("{}", value + 0.0)
        };
    }
    let digits = (1..=17)
        .find(|&d| {
            let rounded: f64 = format!("{:.*e}", d - 1, value).parse().unwrap_or(f64::NAN);
            ((rounded - value) / value).abs() <= 1e-9
        })
        .unwrap_or(17);
    if scientific {
        format!("{:.*e}", digits - 1, value)
    } else {
        let exponent = value.abs().log10().floor() as i32;
        let decimals = (digits as i32 - 1 - exponent).max(0) as usize;
        format!("{value:.decimals$}")
    }
}

/// Labels for an axis's ticks at `values`: each in its shortest decimal form, as
/// [`tick_label`], but one axis is all plain or all powers of ten (1e-2, 1, 1e2, 1e4, not 0.01,
/// 1, 100, 1e4; 1 to 9 stay plain). A label equal to an earlier one (ticks closer than 1e-9
/// relative) is left empty, so no two ticks read the same.
pub fn tick_labels(values: &[f64]) -> Vec<String> {
    let scientific = !values.iter().all(|&v| plain_range(v));
    let mut labels: Vec<String> = Vec::with_capacity(values.len());
    for &v in values {
        let label = format_tick(v, scientific && !(1.0..10.0).contains(&v.abs()));
        labels.push(if labels.contains(&label) {
            String::new()
        } else {
            label
        });
    }
    labels
}
