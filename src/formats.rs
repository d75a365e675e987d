//! The packing file formats (`run --packing-format csv,npy,xyz,gsd`, `polyrsa convert`): one
//! placed shape per row in placement order, in polyrsa's world coordinates (the world from 0 to
//! its sides), angle in radians (counter-clockwise), time the dimensionless RSA time of the
//! placement.
//!
//! - **csv** (`packing.csv`): `x,y,angle,time`, shortest round-trip decimals
//!   ([`crate::results::write_packing`]).
//! - **npy** (`packing.npy`): one float64 array of shape (N, 4), columns x, y, angle, time,
//!   little-endian (`<f8`), C order, an NPY v1.0 header in numpy's own form (read back through
//!   the `npyz` crate); (N, 3) without times (a file converted from one that had none).
//! - **xyz** (`packing.xyz`): extended XYZ (ASE, OVITO): the count, a comment line with
//!   `Lattice="Lx 0 0 0 Ly 0 0 0 0"`, `Properties=species:S:1:pos:R:3:orientation:R:4:angle:R:1:time:R:1`
//!   and `pbc="T T F"`, then one row per shape: species `A`, x y 0, the unit quaternion
//!   (x, y, z, w) = (0, 0, sin(angle/2), cos(angle/2)) (OVITO's component order), the angle
//!   and the time, in shortest round-trip decimals (so the file reads back bit for bit).
//! - **gsd** (`packing.gsd`): one frame of the HOOMD schema (through glotzerlab's `hoomd-gsd`
//!   file layer): `configuration/dimensions` 2, `configuration/box` (Lx, Ly, 0, 0, 0, 0),
//!   `particles/N`, `particles/types` ["A"], `particles/typeid` (all 0),
//!   `particles/position` (float32, centred as HOOMD expects: x - Lx/2, y - Ly/2, z = 0, in
//!   [-L/2, L/2)), `particles/orientation` (float32 unit quaternions (w, x, y, z) =
//!   (cos(angle/2), 0, 0, sin(angle/2))) and `particles/type_shapes`, a `SphereUnion` of the
//!   shape's disks (`centers` [x, y, 0], `diameters` 2r), so that OVITO draws the polydisks.
//!   Float32 loses the packing's precision (two shapes a few 1e-6 apart may overlap in it), so
//!   the frame also holds the exact rows as `log/particles/polyrsa/packing`: float64 (N, 4) x,
//!   y, angle, time in polyrsa's coordinates, which polyrsa reads back in place of the float32
//!   chunks (a GSD file without it, say HOOMD-blue's, is read from position and orientation,
//!   with no times).
//!
//! gsd and xyz record the box (and gsd the shape), which the rows alone lack: their writers
//! take the run's [`RecordedGeometry`].

use std::io::{BufReader, Write};
use std::path::{Path, PathBuf};

use hoomd_gsd::file_layer::{GsdFile, Mode};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::kernel::Figure;
use crate::results::{self, PackingRows, RecordedGeometry};

/// A packing file's format.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PackingFormat {
    Csv,
    Npy,
    Xyz,
    Gsd,
}

impl PackingFormat {
    /// Every format, in the order a folder's packing files are read when several are present:
    /// the ones that hold the rows exactly first (gsd's exact rows are an extra chunk, absent
    /// from other programs' files).
    pub const ALL: [PackingFormat; 4] = [
        PackingFormat::Csv,
        PackingFormat::Npy,
        PackingFormat::Xyz,
        PackingFormat::Gsd,
    ];

    /// The name on the command line and in results.json: csv, npy, xyz, gsd.
    pub fn name(self) -> &'static str {
        match self {
            PackingFormat::Csv => "csv",
            PackingFormat::Npy => "npy",
            PackingFormat::Xyz => "xyz",
            PackingFormat::Gsd => "gsd",
        }
    }

    /// The file name's extension, with its dot (`.csv`).
    pub fn extension(self) -> &'static str {
        match self {
            PackingFormat::Csv => ".csv",
            PackingFormat::Npy => ".npy",
            PackingFormat::Xyz => ".xyz",
            PackingFormat::Gsd => ".gsd",
        }
    }

    pub fn from_name(name: &str) -> Option<PackingFormat> {
        PackingFormat::ALL
            .into_iter()
            .find(|f| f.name().eq_ignore_ascii_case(name.trim()))
    }

    /// The format a file's extension names (case ignored), if any.
    pub fn of_path(path: &Path) -> Option<PackingFormat> {
        path.extension()
            .and_then(|e| e.to_str())
            .and_then(PackingFormat::from_name)
    }

    /// Whether writing this format needs the shape and the box (gsd, xyz).
    pub fn needs_geometry(self) -> bool {
        matches!(self, PackingFormat::Gsd | PackingFormat::Xyz)
    }
}

impl std::fmt::Display for PackingFormat {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// `formats` sorted, each once; empty is refused (naming the flag).
pub fn normalise(formats: &[PackingFormat]) -> Result<Vec<PackingFormat>> {
    let mut formats = formats.to_vec();
    formats.sort_unstable();
    formats.dedup();
    if formats.is_empty() {
        return Err(Error::Input(
            "--packing-format: name at least one of csv, npy, xyz, gsd".into(),
        ));
    }
    Ok(formats)
}

/// Whether `formats` is the default, csv alone (results.json and series.json then leave the
/// field out, so that their files stay as they were).
pub fn only_csv(formats: &[PackingFormat]) -> bool {
    formats == [PackingFormat::Csv]
}

/// The default list: csv alone.
pub fn csv_only() -> Vec<PackingFormat> {
    vec![PackingFormat::Csv]
}

/// Bytes of a CSV row, about (four shortest round-trip numbers of up to 17 digits, their signs,
/// points and commas): what [`csv_size_note`] estimates with.
const CSV_ROW_BYTES: f64 = 75.0;

/// Above this, a packing.csv is worth a note naming npy.
const LARGE_CSV_BYTES: f64 = 1e9;

/// The note `run` gives once when each packing.csv of a series of `area`-sized worlds of a
/// shape of area `shape_area` would pass 1 GB (about 0.6 of the world covered at
/// saturation): None when it would not, or when csv is not written.
pub fn csv_size_note(
    formats: &[PackingFormat],
    world_area: f64,
    shape_area: f64,
) -> Option<String> {
    if !formats.contains(&PackingFormat::Csv) || shape_area.is_nan() || shape_area <= 0.0 {
        return None;
    }
    let shapes = 0.6 * world_area / shape_area;
    let bytes = shapes * CSV_ROW_BYTES;
    (bytes > LARGE_CSV_BYTES).then(|| {
        format!(
            "note: each packing.csv will be about {:.1} GB (about {:.2e} shapes at about {} bytes \
             a row); --packing-format npy writes the same numbers exactly in 32 bytes a shape \
             (--packing-format npy, or csv,npy for both)",
            bytes / 1e9,
            shapes,
            CSV_ROW_BYTES
        )
    })
}

/// Writes a packing's rows to `path` in `format` (atomically, as every file polyrsa writes);
/// gsd and xyz record `geometry`'s box (and gsd its shape). `times` None: a file without the
/// time column (csv and xyz) or with three columns (npy, gsd's exact rows).
pub fn write(
    path: &Path,
    format: PackingFormat,
    figures: &[Figure],
    times: Option<&[f64]>,
    geometry: &RecordedGeometry,
) -> Result<()> {
    if let Some(times) = times {
        assert_eq!(figures.len(), times.len(), "a time for every figure");
    }
    match format {
        PackingFormat::Csv => results::write_csv(path, figures, times),
        PackingFormat::Npy => write_npy(path, figures, times),
        PackingFormat::Xyz => write_xyz(path, figures, times, geometry),
        PackingFormat::Gsd => write_gsd(path, figures, times, geometry),
    }
}

/// Reads a packing file of any format, known by its extension (a name of another extension is
/// read as csv, as before there were formats). A file that does not parse is bad input naming
/// it.
pub fn read(path: &Path) -> Result<PackingRows> {
    match PackingFormat::of_path(path) {
        Some(PackingFormat::Npy) => read_npy(path),
        Some(PackingFormat::Xyz) => read_xyz(path),
        Some(PackingFormat::Gsd) => read_gsd(path),
        Some(PackingFormat::Csv) | None => results::read_csv(path),
    }
}

/// An error of `path` for a person: the file, and `what`.
fn bad(path: &Path, what: impl std::fmt::Display) -> Error {
    Error::Input(format!("{}: {what}", path.display()))
}

/// `error` and its sources, joined by ": " (the GSD layer's errors keep their detail there).
fn with_sources(error: &dyn std::error::Error) -> String {
    let mut text = error.to_string();
    let mut source = error.source();
    while let Some(inner) = source {
        text.push_str(": ");
        text.push_str(&inner.to_string());
        source = inner.source();
    }
    text
}

// ---------------------------------------------------------------------------------------------
// npy

/// The NPY v1.0 header of a float64 array of `rows` x `columns`, C order, as numpy writes it:
/// the magic, the version, the header's length (u16, little-endian) and the dict padded with
/// spaces and a newline so that the data start at a multiple of 64 bytes.
pub fn npy_header(rows: u64, columns: u64) -> Vec<u8> {
    let dict =
        format!("{{'descr': '<f8', 'fortran_order': False, 'shape': ({rows}, {columns}), }}");
    let total = (10 + dict.len() + 1).div_ceil(64) * 64;
    let mut header = Vec::with_capacity(total);
    header.extend_from_slice(b"\x93NUMPY\x01\x00");
    // at most 2 x 20 digits: far below v1.0's 65535 bytes
    header.extend_from_slice(&((total - 10) as u16).to_le_bytes());
    header.extend_from_slice(dict.as_bytes());
    header.resize(total - 1, b' ');
    header.push(b'\n');
    header
}

/// The header is written here, in numpy's own form, which every reader parses (npyz would write
/// the shape as `(N, 4, )`); the rows as little-endian float64. npyz reads them back.
fn write_npy(path: &Path, figures: &[Figure], times: Option<&[f64]>) -> Result<()> {
    let columns: u64 = if times.is_some() { 4 } else { 3 };
    let header = npy_header(figures.len() as u64, columns);
    results::write_atomic_with(path, &mut |out| {
        out.write_all(&header)?;
        let mut buffer = Vec::with_capacity(1 << 16);
        for (row, f) in figures.iter().enumerate() {
            buffer.extend_from_slice(&f.x.to_le_bytes());
            buffer.extend_from_slice(&f.y.to_le_bytes());
            buffer.extend_from_slice(&f.angle.to_le_bytes());
            if let Some(times) = times {
                buffer.extend_from_slice(&times[row].to_le_bytes());
            }
            if buffer.len() >= (1 << 16) - 32 {
                out.write_all(&buffer)?;
                buffer.clear();
            }
        }
        out.write_all(&buffer)
    })
}

fn read_npy(path: &Path) -> Result<PackingRows> {
    let file = std::fs::File::open(path).map_err(|e| bad(path, e))?;
    let size = file.metadata().map_err(|e| bad(path, e))?.len();
    let npy = npyz::NpyFile::new(BufReader::new(file))
        .map_err(|e| bad(path, format!("not an NPY file polyrsa can read: {e}")))?;
    let expected = "a float64 array of shape (N, 4) (x, y, angle, time) or (N, 3)";
    let shape = npy.shape().to_vec();
    let (rows, columns) = match shape[..] {
        [rows, columns @ (3 | 4)] => (rows, columns),
        _ => return Err(bad(path, format!("shape {shape:?}: expected {expected}"))),
    };
    // the header's claim against the file's size, before anything is allocated for it
    let claimed = rows.checked_mul(columns * 8);
    if claimed.is_none_or(|bytes| bytes > size) {
        return Err(bad(
            path,
            format!("its header says {rows} rows, more than the file's {size} bytes hold"),
        ));
    }
    let order = npy.order();
    let values: Vec<f64> = npy
        .into_vec::<f64>()
        .map_err(|e| bad(path, format!("{e} (expected {expected})")))?;
    let (rows, columns) = (rows as usize, columns as usize);
    let at = |row: usize, column: usize| match order {
        npyz::Order::C => values[row * columns + column],
        npyz::Order::Fortran => values[column * rows + row],
    };
    rows_of(path, rows, columns == 4, at)
}

/// The rows of a table read by `at(row, column)` (columns x, y, angle and, with `timed`, time),
/// every value finite, else bad input naming the row (1-based).
fn rows_of(
    path: &Path,
    rows: usize,
    timed: bool,
    at: impl Fn(usize, usize) -> f64,
) -> Result<PackingRows> {
    let mut figures = Vec::with_capacity(rows);
    let mut times = timed.then(|| Vec::with_capacity(rows));
    for row in 0..rows {
        let columns = if timed { 4 } else { 3 };
        if let Some(column) = (0..columns).find(|&c| !at(row, c).is_finite()) {
            return Err(bad(
                path,
                format!(
                    "row {}: column {} is {} (every value must be finite)",
                    row + 1,
                    ["x", "y", "angle", "time"][column],
                    at(row, column)
                ),
            ));
        }
        figures.push(Figure {
            x: at(row, 0),
            y: at(row, 1),
            angle: at(row, 2),
        });
        if let Some(times) = times.as_mut() {
            times.push(at(row, 3));
        }
    }
    Ok(PackingRows { figures, times })
}

// ---------------------------------------------------------------------------------------------
// extended XYZ

/// The species of every row (gsd's one type has the same name).
const SPECIES: &str = "A";

fn write_xyz(
    path: &Path,
    figures: &[Figure],
    times: Option<&[f64]>,
    geometry: &RecordedGeometry,
) -> Result<()> {
    let world = geometry.world;
    // OVITO and ASE wrap nothing across a free or walled box's edges
    let pbc = match geometry.boundary.is_periodic() {
        true => "T T F",
        false => "F F F",
    };
    let properties = match times {
        Some(_) => "species:S:1:pos:R:3:orientation:R:4:angle:R:1:time:R:1",
        None => "species:S:1:pos:R:3:orientation:R:4:angle:R:1",
    };
    let header = format!(
        "{}\nLattice=\"{} 0 0 0 {} 0 0 0 0\" Properties={properties} pbc=\"{pbc}\"\n",
        figures.len(),
        world[0],
        world[1]
    );
    results::write_rows(path, header.as_bytes(), figures, times, &|text, f, t| {
        let (s, c) = (0.5 * f.angle).sin_cos();
        write!(text, "{SPECIES} {} {} 0 0 0 {s} {c} {}", f.x, f.y, f.angle)?;
        if let Some(t) = t {
            write!(text, " {t}")?;
        }
        writeln!(text)
    })
}

/// An extended XYZ comment line's `key=value` pairs (values in double quotes may hold spaces).
fn xyz_keys(comment: &str) -> Vec<(String, String)> {
    let mut pairs = Vec::new();
    let mut rest = comment.trim();
    while !rest.is_empty() {
        let (key, after) = match rest.find(['=', ' ', '\t']) {
            Some(at) if rest[at..].starts_with('=') => (&rest[..at], &rest[at + 1..]),
            Some(at) => {
                // a bare word (a flag): no value
                pairs.push((rest[..at].to_string(), String::new()));
                rest = rest[at..].trim_start();
                continue;
            }
            None => {
                pairs.push((rest.to_string(), String::new()));
                break;
            }
        };
        let (value, after) = match after.strip_prefix('"') {
            Some(quoted) => match quoted.find('"') {
                Some(end) => (&quoted[..end], &quoted[end + 1..]),
                None => (quoted, ""),
            },
            None => match after.find([' ', '\t']) {
                Some(end) => (&after[..end], &after[end..]),
                None => (after, ""),
            },
        };
        pairs.push((key.to_string(), value.to_string()));
        rest = after.trim_start();
    }
    pairs
}

fn read_xyz(path: &Path) -> Result<PackingRows> {
    let text = std::fs::read_to_string(path).map_err(|e| bad(path, e))?;
    let mut lines = text.lines();
    let count_line = lines.next().unwrap_or("");
    let count: usize = count_line.trim().parse().map_err(|_| {
        bad(
            path,
            format!("line 1: expected the number of shapes, found {count_line:?}"),
        )
    })?;
    let comment = lines.next().ok_or_else(|| bad(path, "line 2: missing"))?;
    let keys = xyz_keys(comment);
    let properties = keys
        .iter()
        .find(|(k, _)| k.eq_ignore_ascii_case("properties"))
        .map_or("species:S:1:pos:R:3", |(_, v)| v.as_str());
    // each property's first column and width
    let fields: Vec<&str> = properties.split(':').collect();
    if !fields.len().is_multiple_of(3) {
        return Err(bad(
            path,
            format!("line 2: Properties={properties:?} is not name:type:count triples"),
        ));
    }
    let mut columns = std::collections::HashMap::new();
    let mut next = 0usize;
    for triple in fields.chunks(3) {
        let width: usize = triple[2].parse().map_err(|_| {
            bad(
                path,
                format!("line 2: Properties: {:?} is not a column count", triple[2]),
            )
        })?;
        columns.insert(triple[0].to_ascii_lowercase(), (next, width, triple[1]));
        next += width;
    }
    let real = |name: &str, width: usize| -> Result<Option<usize>> {
        match columns.get(name) {
            None => Ok(None),
            Some(&(at, w, kind)) if w == width && kind.eq_ignore_ascii_case("R") => Ok(Some(at)),
            Some(_) => Err(bad(
                path,
                format!("line 2: Properties: {name} must be R:{width} (real, {width} columns)"),
            )),
        }
    };
    let pos = real("pos", 3)?.ok_or_else(|| bad(path, "line 2: Properties has no pos:R:3"))?;
    let angle = real("angle", 1)?;
    let orientation = real("orientation", 4)?;
    let time = real("time", 1)?;
    let mut figures = Vec::with_capacity(count.min(1 << 24));
    let mut times = time.map(|_| Vec::with_capacity(count.min(1 << 24)));
    for row in 0..count {
        let number = row + 3;
        let line = lines.next().ok_or_else(|| {
            bad(
                path,
                format!("line {number}: missing: the file says {count} shapes, it has {row}"),
            )
        })?;
        let values: Vec<&str> = line.split_whitespace().collect();
        if values.len() != next {
            return Err(bad(
                path,
                format!(
                    "line {number}: {} columns, Properties names {next}",
                    values.len()
                ),
            ));
        }
        let value = |column: usize| -> Result<f64> {
            values[column]
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| {
                    bad(
                        path,
                        format!(
                            "line {number}: column {}: {:?} is not a finite number",
                            column + 1,
                            values[column]
                        ),
                    )
                })
        };
        let theta = match (angle, orientation) {
            (Some(at), _) => value(at)?,
            (None, Some(at)) => 2.0 * value(at + 2)?.atan2(value(at + 3)?),
            (None, None) => 0.0,
        };
        figures.push(Figure {
            x: value(pos)?,
            y: value(pos + 1)?,
            angle: theta,
        });
        if let (Some(times), Some(at)) = (times.as_mut(), time) {
            times.push(value(at)?);
        }
    }
    Ok(PackingRows { figures, times })
}

// ---------------------------------------------------------------------------------------------
// GSD

/// The exact rows in a polyrsa GSD file: float64 (N, 4) x, y, angle, time (or (N, 3)).
pub const GSD_EXACT_ROWS: &str = "log/particles/polyrsa/packing";
/// The boundary of a free or walled packing (`run --boundary`), one text row ("free", "wall"):
/// HOOMD-blue's box is periodic, so the file says what the box's edges were. Absent: periodic.
pub const GSD_BOUNDARY: &str = "log/polyrsa/boundary";

/// A `SphereUnion` of `geometry`'s disks: the GSD shape visualisation specification's
/// `type_shapes` entry (centers [x, y, 0], diameters 2r).
pub fn sphere_union(geometry: &RecordedGeometry) -> String {
    let centers: Vec<[f64; 3]> = geometry.disks.iter().map(|d| [d.x, d.y, 0.0]).collect();
    let diameters: Vec<f64> = geometry.disks.iter().map(|d| 2.0 * d.r).collect();
    serde_json::json!({
        "type": "SphereUnion",
        "centers": centers,
        "diameters": diameters,
    })
    .to_string()
}

/// A GSD position from polyrsa's: centred on the box (HOOMD's box runs from -L/2 to L/2), in
/// float32, and kept below L/2 where rounding would reach it.
fn centred(v: f64, side: f64) -> f32 {
    let half = (0.5 * side) as f32;
    let mut p = (v - 0.5 * side) as f32;
    if p >= half {
        p -= side as f32;
    }
    if p < -half {
        p += side as f32;
    }
    p
}

/// Writes a chunk of text rows (`particles/types`, `particles/type_shapes`): uint8, one row per
/// string, as wide as the longest and a terminating zero (the zeros after a string are its
/// padding, as in the gsd package's own files). The GSD layer takes a width known when compiled,
/// so the width is the smallest of a few that fits; None when even the largest does not.
fn write_text_rows(file: &mut GsdFile, name: &str, rows: &[String]) -> Option<std::io::Result<()>> {
    let need = rows.iter().map(String::len).max().unwrap_or(0) + 1;
    fn padded<const W: usize>(text: &str) -> [u8; W] {
        let mut row = [0u8; W];
        row[..text.len()].copy_from_slice(text.as_bytes());
        row
    }
    macro_rules! widths {
        ($($width:literal),*) => {
            $(
                if need <= $width {
                    return Some(
                        file.write_arrays(name, rows.iter().map(|s| padded::<$width>(s)))
                            .map_err(other),
                    );
                }
            )*
        };
    }
    widths!(64, 256, 1024, 4096, 16384, 65536);
    None
}

/// A GSD layer's error as an I/O error whose message keeps its sources.
fn other(error: impl std::error::Error) -> std::io::Error {
    std::io::Error::other(with_sources(&error))
}

fn write_gsd(
    path: &Path,
    figures: &[Figure],
    times: Option<&[f64]>,
    geometry: &RecordedGeometry,
) -> Result<()> {
    let [lx, ly] = geometry.world;
    let shape = sphere_union(geometry);
    let mut shape_left_out = false;
    results::write_atomic_file(path, &mut |temporary| {
        let application = format!("polyrsa {}", env!("CARGO_PKG_VERSION"));
        let mut file = GsdFile::create(temporary, &application, "hoomd", (1, 4)).map_err(other)?;
        file.write_scalars("configuration/step", [0u64])
            .map_err(other)?;
        file.write_scalars("configuration/dimensions", [2u8])
            .map_err(other)?;
        file.write_scalars(
            "configuration/box",
            [lx as f32, ly as f32, 0.0, 0.0, 0.0, 0.0],
        )
        .map_err(other)?;
        let n = u32::try_from(figures.len()).map_err(other)?;
        file.write_scalars("particles/N", [n]).map_err(other)?;
        write_text_rows(&mut file, "particles/types", &[SPECIES.to_string()])
            .expect("a short type name fits")?;
        match write_text_rows(
            &mut file,
            "particles/type_shapes",
            std::slice::from_ref(&shape),
        ) {
            Some(written) => written?,
            None => shape_left_out = true,
        }
        // HOOMD-blue's box is always periodic, so a free or walled packing says so beside it
        // (a periodic one's file stays as it was)
        if !geometry.boundary.is_periodic() {
            write_text_rows(
                &mut file,
                GSD_BOUNDARY,
                &[geometry.boundary.name().to_string()],
            )
            .expect("a boundary's name fits")?;
        }
        if n > 0 {
            file.write_scalars("particles/typeid", figures.iter().map(|_| 0u32))
                .map_err(other)?;
            file.write_arrays(
                "particles/position",
                figures
                    .iter()
                    .map(|f| [centred(f.x, lx), centred(f.y, ly), 0.0f32]),
            )
            .map_err(other)?;
            file.write_arrays(
                "particles/orientation",
                figures.iter().map(|f| {
                    let (s, c) = (0.5 * f.angle).sin_cos();
                    [c as f32, 0.0, 0.0, s as f32]
                }),
            )
            .map_err(other)?;
            match times {
                Some(times) => file.write_arrays(
                    GSD_EXACT_ROWS,
                    figures
                        .iter()
                        .zip(times)
                        .map(|(f, &t)| [f.x, f.y, f.angle, t]),
                ),
                None => {
                    file.write_arrays(GSD_EXACT_ROWS, figures.iter().map(|f| [f.x, f.y, f.angle]))
                }
            }
            .map_err(other)?;
        }
        file.end_frame().map_err(other)?;
        file.sync_all().map_err(other)?;
        Ok(())
    })?;
    if shape_left_out {
        crate::tell!(
            "warning: {}: the shape's SphereUnion ({} bytes of JSON) is too long for \
             particles/type_shapes (at most 65535): left out, so OVITO draws spheres",
            path.display(),
            shape.len()
        );
    }
    Ok(())
}

thread_local! {
    /// Set while a GSD file is read: the GSD layer asserts on some damaged indexes, and that
    /// panic, caught, is reported as a bad file, not printed as a crash.
    static READING_GSD: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Runs `read`, turning a panic inside it (the GSD layer's assertions on a damaged file) into
/// bad input naming `path`, without the panic's message on stderr.
fn quietly<T>(path: &Path, read: impl FnOnce() -> Result<T>) -> Result<T> {
    static HOOK: std::sync::Once = std::sync::Once::new();
    HOOK.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if !READING_GSD.with(|reading| reading.get()) {
                previous(info);
            }
        }));
    });
    READING_GSD.with(|reading| reading.set(true));
    let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(read));
    READING_GSD.with(|reading| reading.set(false));
    outcome.unwrap_or_else(|_| {
        Err(bad(
            path,
            "not a GSD file polyrsa can read: its index is damaged",
        ))
    })
}

fn read_gsd(path: &Path) -> Result<PackingRows> {
    quietly(path, || read_gsd_frame(path))
}

fn read_gsd_frame(path: &Path) -> Result<PackingRows> {
    let gsd_error = |e: &dyn std::error::Error| bad(path, format!("GSD: {}", with_sources(e)));
    // the GSD layer maps the file: read it only when it is a file (a folder would fail later)
    if !path.is_file() {
        return Err(bad(path, "no such file"));
    }
    let file = GsdFile::open(path, Mode::Read).map_err(|e| gsd_error(&e))?;
    if file.n_frames() == 0 {
        return Err(bad(path, "GSD: the file has no frame"));
    }
    let frame = 0;
    let n = match file.find_chunk(frame, "particles/N") {
        Some(_) => file
            .iter_scalars::<u32>(frame, "particles/N")
            .map_err(|e| gsd_error(&e))?
            .next()
            .unwrap_or(0) as usize,
        None => 0,
    };
    if let Some(entry) = file.find_chunk(frame, GSD_EXACT_ROWS) {
        let rows = entry.rows() as usize;
        if rows != n {
            return Err(bad(
                path,
                format!("GSD: {GSD_EXACT_ROWS} has {rows} rows, particles/N is {n}"),
            ));
        }
        let values: Vec<f64> = match entry.columns() {
            4 => file
                .iter_arrays::<f64, 4>(frame, GSD_EXACT_ROWS)
                .map_err(|e| gsd_error(&e))?
                .flatten()
                .collect(),
            3 => file
                .iter_arrays::<f64, 3>(frame, GSD_EXACT_ROWS)
                .map_err(|e| gsd_error(&e))?
                .flatten()
                .collect(),
            other => {
                return Err(bad(
                    path,
                    format!("GSD: {GSD_EXACT_ROWS} has {other} columns, expected 4 or 3"),
                ))
            }
        };
        let columns = entry.columns() as usize;
        return rows_of(path, rows, columns == 4, |row, column| {
            values[row * columns + column]
        });
    }
    if n == 0 && file.application().starts_with("polyrsa") {
        // polyrsa writes no chunk of zero rows (GSD readers differ on them): an empty packing
        // of its own, whose times are as known as its rows
        return Ok(PackingRows {
            figures: Vec::new(),
            times: Some(Vec::new()),
        });
    }
    // another program's file: float32 positions (centred) and orientations, no times
    let side = match file.find_chunk(frame, "configuration/box") {
        Some(_) => {
            let values: Vec<f32> = file
                .iter_scalars::<f32>(frame, "configuration/box")
                .map_err(|e| gsd_error(&e))?
                .collect();
            if values.len() < 2 {
                return Err(bad(path, "GSD: configuration/box has fewer than 2 values"));
            }
            [f64::from(values[0]), f64::from(values[1])]
        }
        None => [1.0, 1.0],
    };
    let positions: Vec<[f32; 3]> = match n {
        0 => Vec::new(),
        _ => file
            .iter_arrays::<f32, 3>(frame, "particles/position")
            .map_err(|e| gsd_error(&e))?
            .collect(),
    };
    let orientations: Option<Vec<[f32; 4]>> = match file.find_chunk(frame, "particles/orientation")
    {
        Some(_) if n > 0 => Some(
            file.iter_arrays::<f32, 4>(frame, "particles/orientation")
                .map_err(|e| gsd_error(&e))?
                .collect(),
        ),
        _ => None,
    };
    if positions.len() != n || orientations.as_ref().is_some_and(|o| o.len() != n) {
        return Err(bad(
            path,
            format!("GSD: particles/N is {n}, but position or orientation has another count"),
        ));
    }
    let tau = std::f64::consts::TAU;
    rows_of(path, n, false, |row, column| match column {
        0 => f64::from(positions[row][0]) + 0.5 * side[0],
        1 => f64::from(positions[row][1]) + 0.5 * side[1],
        _ => orientations.as_ref().map_or(0.0, |o| {
            let [w, _, _, z] = o[row];
            (2.0 * f64::from(z).atan2(f64::from(w))).rem_euclid(tau)
        }),
    })
}

// ---------------------------------------------------------------------------------------------
// convert

/// `polyrsa convert IN OUT`: a packing file in another format, both known by their extensions.
#[derive(Clone, Debug)]
pub struct ConvertRequest {
    pub input: PathBuf,
    pub output: PathBuf,
    /// the results.json giving the shape and box for gsd and xyz output (None: the one beside
    /// the input)
    pub results: Option<PathBuf>,
    /// replace `output` when it exists (never the input)
    pub force: bool,
}

/// What a conversion wrote.
#[derive(Clone, Debug)]
pub struct Converted {
    pub rows: usize,
    pub format: PackingFormat,
    /// whether the rows had their times of placement (csv, npy and xyz write them only then)
    pub timed: bool,
}

/// The format `path`'s extension names, or bad input naming `what` (IN or OUT).
fn format_of(path: &Path, what: &str) -> Result<PackingFormat> {
    PackingFormat::of_path(path).ok_or_else(|| {
        Error::Input(format!(
            "{what} {}: the extension must name a format: .csv, .npy, .xyz or .gsd",
            path.display()
        ))
    })
}

/// The shape and box for `input`'s packing: from `results` or the results.json beside it (the
/// run whose packing file it is, by its seed, else the first).
fn geometry_for(input: &Path, results: Option<&Path>) -> Result<RecordedGeometry> {
    let beside = input
        .parent()
        .map_or_else(|| PathBuf::from("results.json"), |p| p.join("results.json"));
    let path = results.map_or(beside, Path::to_path_buf);
    if !path.is_file() {
        return Err(Error::Input(format!(
            "{}: not found; gsd and xyz record the shape and the box, which polyrsa takes from \
             the results.json of the run (give it with --results FILE)",
            path.display()
        )));
    }
    let file = results::read_results(&path)?;
    let seed = input
        .file_stem()
        .and_then(|s| s.to_str())
        .and_then(|s| s.strip_prefix("packing_"))
        .and_then(|s| s.parse::<u64>().ok());
    let run = seed
        .and_then(|seed| {
            file.runs
                .iter()
                .find(|r| r.configuration.seed == Some(seed))
        })
        .or(file.runs.first())
        .ok_or_else(|| Error::Input(format!("{}: holds no runs", path.display())))?;
    results::recorded_geometry(run, &path.display().to_string())
}

/// Carries out `request`: reads the input (any format), writes the output (atomically). Refuses
/// (bad input) unknown extensions, the same file for both, an existing output without `force`,
/// and gsd or xyz output without a results.json to take the shape and box from.
pub fn convert(request: &ConvertRequest) -> Result<Converted> {
    let (input, output) = (&request.input, &request.output);
    format_of(input, "IN")?;
    let format = format_of(output, "OUT")?;
    let same = match (input.canonicalize(), output.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => input == output,
    };
    if same {
        return Err(Error::Input(format!(
            "OUT {}: is IN; write the conversion to another file",
            output.display()
        )));
    }
    if output.exists() && !request.force {
        return Err(Error::Input(format!(
            "OUT {}: exists; pass --force to replace it, or choose another name",
            output.display()
        )));
    }
    if output.is_dir() {
        return Err(Error::Input(format!(
            "OUT {}: is a folder",
            output.display()
        )));
    }
    let geometry = match format.needs_geometry() {
        true => geometry_for(input, request.results.as_deref())?,
        false => RecordedGeometry {
            disks: Vec::new(),
            world: [0.0, 0.0],
            boundary: Default::default(),
        },
    };
    let rows = read(input)?;
    write(
        output,
        format,
        &rows.figures,
        rows.times.as_deref(),
        &geometry,
    )?;
    Ok(Converted {
        rows: rows.figures.len(),
        format,
        timed: rows.times.is_some(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn xyz_keys_read_quoted_values() {
        let keys = xyz_keys(
            r#"Lattice="1 0 0 0 2 0 0 0 0" Properties=species:S:1:pos:R:3 pbc="T T F" flag"#,
        );
        assert_eq!(keys[0], ("Lattice".into(), "1 0 0 0 2 0 0 0 0".into()));
        assert_eq!(keys[1], ("Properties".into(), "species:S:1:pos:R:3".into()));
        assert_eq!(keys[2], ("pbc".into(), "T T F".into()));
        assert_eq!(keys[3], ("flag".into(), String::new()));
    }

    #[test]
    fn centred_positions_stay_inside_the_box() {
        for &(v, side) in &[(0.0, 10.0), (9.999_999_999, 10.0), (5.0, 10.0), (3.3, 7.7)] {
            let p = centred(v, side);
            assert!(
                p >= -(0.5 * side) as f32 && p < (0.5 * side) as f32,
                "{v} {side}: {p}"
            );
        }
    }

    #[test]
    fn the_size_note_names_npy_only_past_a_gigabyte() {
        let csv = [PackingFormat::Csv];
        assert!(csv_size_note(&csv, 1e4, 0.4).is_none());
        let note = csv_size_note(&csv, 1e7, 0.4).expect("a note");
        assert!(note.contains("--packing-format npy"), "{note}");
        assert!(csv_size_note(&[PackingFormat::Npy], 1e7, 0.4).is_none());
    }
}
