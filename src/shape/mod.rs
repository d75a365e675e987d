//! The polydisk model: a 2D particle that is the union of a few disks.
//!
//! A [`Shape`] is validated and centred once, at initialisation (thesis 3.2.3, "shape
//! optimisation"): its disks are translated so that the centre of their *exact* minimal
//! enclosing circle is the origin, which makes the enclosing radius R, and so the smallest
//! usable cell side 2R, as small as possible. The shape's area is the exact area of the
//! union of its disks (the thesis used a Monte Carlo estimate through Shapely).
//!
//! Sources of shapes: the builtin catalogue ([`Shape::builtin`]), a JSON list of disks
//! ([`Shape::from_json`]) and RSA3D's `Polydisk` attribute string ([`Shape::from_rsa3d`]).
//!
//! Disks are numbered from 1 in every message, as a user counts them.

mod area;
mod catalogue;
mod enclosing;
mod parse;
mod symmetry;

pub use symmetry::STATED_TOLERANCE as SYMMETRY_TOLERANCE;

pub use area::union_area;
pub use enclosing::minimal_enclosing_circle;
pub use parse::{read_shape_file, MAX_SHAPE_FILE_BYTES};

/// The most disks one shape may have. Overlap tests cost (disks)^2 per pair of shapes, and
/// the kernels keep a shape's disks in fixed-size arrays of this length.
pub const MAX_DISKS: usize = 64;

/// One disk of a polydisk: centre (x, y) relative to the shape's origin, and radius r.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Disk {
    pub x: f64,
    pub y: f64,
    pub r: f64,
}

/// `disks` moved so that the point (x, y) becomes the origin, radii and order kept.
fn moved_to_origin(disks: &[Disk], x: f64, y: f64) -> Vec<Disk> {
    disks
        .iter()
        .map(|d| Disk {
            x: d.x - x,
            y: d.y - y,
            r: d.r,
        })
        .collect()
}

/// The mean of the disks' centres: a local origin for the geometry that works with sums and
/// squares of coordinates, which a shape far from (0, 0) would otherwise swamp.
fn mean_centre(disks: &[Disk]) -> (f64, f64) {
    let count = disks.len() as f64;
    let x = disks.iter().map(|d| d.x).sum::<f64>() / count;
    let y = disks.iter().map(|d| d.y).sum::<f64>() / count;
    (x, y)
}

/// Everything that can be wrong with a shape given by a user. Each message names where the
/// bad value came from (the flag, the file and line, the disk), so that `main` can print it
/// as it is.
#[derive(Debug, thiserror::Error)]
pub enum ShapeError {
    #[error("a shape needs at least one disk")]
    NoDisks,
    #[error("a shape may have at most {max} disks (got {found})")]
    TooManyDisks { found: usize, max: usize },
    #[error("disk {disk}: radius must be > 0 and finite (got {value})")]
    BadRadius { disk: usize, value: f64 },
    #[error("disk {disk}: coordinate {axis} must be finite (got {value})")]
    BadCoordinate { disk: usize, axis: char, value: f64 },
    #[error(
        "shape is out of the computable range (enclosing radius {radius}, area {area}); \
         rescale its coordinates and radii"
    )]
    OutOfRange { radius: f64, area: f64 },
    #[error("unknown builtin shape \"{name}\" (known: {known})")]
    UnknownBuiltin { name: String, known: String },
    #[error("shape file {file}: line {line}: {message}")]
    ShapeFile {
        file: String,
        line: usize,
        message: String,
    },
    #[error("--polydisk: {message}")]
    Polydisk { message: String },
}

/// A validated polydisk, centred on the minimal enclosing circle of its disks.
#[derive(Clone, Debug, PartialEq)]
pub struct Shape {
    disks: Vec<Disk>,
    enclosing_radius: f64,
    area: f64,
    symmetry: u32,
}

impl Shape {
    /// Validates (at least 1 and at most [`MAX_DISKS`] disks, radii finite and > 0,
    /// coordinates finite) and centres the shape on the exact minimal enclosing circle of
    /// its disks: every disk is translated so that the circle's centre is the origin. Disk
    /// order is kept. Duplicate disks and disks inside other disks are kept too (they do not
    /// change the union, the area or any overlap test).
    pub fn new(disks: Vec<Disk>) -> Result<Shape, ShapeError> {
        Shape::check_disks(&disks)?;

        let (cx, cy, _) = minimal_enclosing_circle(&disks);
        let disks = moved_to_origin(&disks, cx, cy);
        // a shape symmetric to the digits its file gives is made exactly symmetric
        let radius = disks
            .iter()
            .map(|d| d.x.hypot(d.y) + d.r)
            .fold(0.0_f64, f64::max);
        let disks = if radius.is_finite() && radius > 0.0 {
            symmetry::symmetrized(disks, radius)
        } else {
            disks
        };
        Shape::finish(disks)
    }

    /// The shape whose disks are exactly `disks`, taken as already centred: validated like
    /// [`Shape::new`] but not moved. Given the disks of a shape made by `Shape::new`, it gives
    /// that shape back bit for bit (re-centring them would not: the enclosing circle of centred
    /// disks is found at the origin only to rounding). For state files, which must resume the
    /// very packing they saved. Disks that are not centred still give a valid shape, whose R
    /// is then larger than the minimal one.
    pub fn from_centred_disks(disks: Vec<Disk>) -> Result<Shape, ShapeError> {
        Shape::check_disks(&disks)?;
        Shape::finish(disks)
    }

    fn check_disks(disks: &[Disk]) -> Result<(), ShapeError> {
        if disks.is_empty() {
            return Err(ShapeError::NoDisks);
        }
        if disks.len() > MAX_DISKS {
            return Err(ShapeError::TooManyDisks {
                found: disks.len(),
                max: MAX_DISKS,
            });
        }
        for (index, disk) in disks.iter().enumerate() {
            let number = index + 1;
            if !disk.x.is_finite() {
                return Err(ShapeError::BadCoordinate {
                    disk: number,
                    axis: 'x',
                    value: disk.x,
                });
            }
            if !disk.y.is_finite() {
                return Err(ShapeError::BadCoordinate {
                    disk: number,
                    axis: 'y',
                    value: disk.y,
                });
            }
            if !(disk.r.is_finite() && disk.r > 0.0) {
                return Err(ShapeError::BadRadius {
                    disk: number,
                    value: disk.r,
                });
            }
        }
        Ok(())
    }

    /// R, area and symmetry of disks in their final (centred) coordinates.
    fn finish(disks: Vec<Disk>) -> Result<Shape, ShapeError> {
        // Recomputed in the stored coordinates, so that "every disk lies within R of the
        // origin" holds exactly as the engine will evaluate it (the cell side relies on it).
        let enclosing_radius = disks
            .iter()
            .map(|d| d.x.hypot(d.y) + d.r)
            .fold(0.0_f64, f64::max);
        let area = union_area(&disks);
        // Squares of coordinates beyond ~1e154 overflow and radii below ~1e-154 underflow;
        // either would make R or the area meaningless.
        if !(enclosing_radius.is_finite()
            && enclosing_radius > 0.0
            && area.is_finite()
            && area > 0.0)
        {
            return Err(ShapeError::OutOfRange {
                radius: enclosing_radius,
                area,
            });
        }
        let symmetry = symmetry::rotational_symmetry(&disks, enclosing_radius);
        Ok(Shape {
            disks,
            enclosing_radius,
            area,
            symmetry,
        })
    }

    /// A shape of the builtin catalogue (see [`Shape::builtin_names`]); every builtin has
    /// enclosing diameter 2R = 1.
    pub fn builtin(name: &str) -> Result<Shape, ShapeError> {
        catalogue::builtin(name)
    }

    /// The names [`Shape::builtin`] accepts.
    pub fn builtin_names() -> &'static [&'static str] {
        catalogue::NAMES
    }

    /// Parses a JSON list of disks, `[{"r": .., "x": .., "y": ..}, ...]` (keys in any
    /// order, no other keys). `source` is the file name used in messages, which give the
    /// line of the offending text: `shape file foo.json: line 3: missing key "r"`.
    pub fn from_json(text: &str, source: &str) -> Result<Shape, ShapeError> {
        parse::from_json(text, source)
    }

    /// Parses RSA3D's `Polydisk` particle attributes: `n xy x1 y1 r1 ... xn yn rn` or
    /// `n rt R1 theta1 r1 ...` (polar centres, theta in radians), optionally followed by
    /// one more number, RSA3D's area, which is accepted and ignored (polyrsa computes the
    /// exact area). Unlike RSA3D, the shape is not rescaled to unit area, and it is centred
    /// on its minimal enclosing circle rather than on a large disk.
    pub fn from_rsa3d(attributes: &str) -> Result<Shape, ShapeError> {
        parse::from_rsa3d(attributes)
    }

    /// The disks, centred: the minimal enclosing circle is centred at the origin.
    pub fn disks(&self) -> &[Disk] {
        &self.disks
    }

    /// R, the radius of the minimal enclosing circle (centred at the origin): the largest
    /// of |centre| + r over the disks.
    pub fn enclosing_radius(&self) -> f64 {
        self.enclosing_radius
    }

    /// The exact area of the union of the disks.
    pub fn area(&self) -> f64 {
        self.area
    }

    /// The order of rotational symmetry about the origin: the largest n in 1..=12 such that
    /// the rotation by 2 pi / n maps the set of disks onto itself (centres and radii within
    /// 1e-12 R). [`Shape::new`] first makes a shape that is symmetric within
    /// [`SYMMETRY_TOLERANCE`] (1e-6 R) exactly symmetric, moving its disks by at most
    /// that: a file's rounded digits (sqrt(3)/2 as 0.8660254) keep the symmetry they describe. A shape whose disks are all centred at the origin (a single disk) returns 0,
    /// meaning any rotation maps it onto itself. The engine draws angles in [0, 2 pi / n).
    pub fn rotational_symmetry(&self) -> u32 {
        self.symmetry
    }
}
