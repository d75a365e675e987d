//! The builtin shapes: the thesis's benchmark shapes, each with enclosing diameter 2R = 1
//! (so that the thesis's cell side c = 1 is the smallest allowed, c = 2R).
//!
//! Sources. The thesis (J. Wida, "Random Sequential Adsorption of particles built of disks
//! using GPU", MSc thesis, Jagiellonian University, supervised by M. Cieśla) names its
//! shapes but does not list them. Its code, the public repository `jakubwida/MasterThesis`,
//! defines them: `Code/Launcher.py` (`_generate_dimer`, `_generate_fibrinogen`, the
//! `common_configs` dimer_x01, dimer_x05, dimer_x09 and fibrinogen) and `Code/World.py`
//! (`config_1` .. `config_7`, "figure configs for future use: all fit into 1.0 cell size",
//! each a list of (radius, x, y)). The geometry below is restated from those definitions.

use super::{Disk, Shape, ShapeError};

/// The names [`builtin`] accepts, in the order `--help` lists them.
pub(super) const NAMES: &[&str] = &[
    "disk",
    "dimer_x01",
    "dimer_x05",
    "dimer_x09",
    "fibrinogen",
    "config1",
    "config2",
    "config3",
    "config4",
    "config5",
    "config6",
    "config7",
];

pub(super) fn builtin(name: &str) -> Result<Shape, ShapeError> {
    let disks = match name {
        "disk" => vec![disk(0.0, 0.0, 0.5)],
        "dimer_x01" => dimer(0.1),
        "dimer_x05" => dimer(0.5),
        "dimer_x09" => dimer(0.9),
        "fibrinogen" => fibrinogen(),
        "config1" => config1(),
        "config2" => config2(),
        "config3" => config3(),
        "config4" => config4(),
        "config5" => config5(),
        "config6" => config6(),
        "config7" => config7(),
        _ => {
            return Err(ShapeError::UnknownBuiltin {
                name: name.to_string(),
                known: NAMES.join(", "),
            })
        }
    };
    Shape::new(disks)
}

fn disk(x: f64, y: f64, r: f64) -> Disk {
    Disk { x, y, r }
}

/// A dimer in the thesis code's parametrisation (`_generate_dimer(x)`): two equal disks of
/// radius r whose centres are 2 x r apart, x in [0, 1] (x = 1: touching disks). With r = 1 / (2x + 2) the enclosing diameter
/// 2 x r + 2 r is 1. dimer_x05 is the thesis's benchmark shape (its figure 4.1): two disks
/// of radius 1/3 whose centres are a radius, 1/3, apart.
fn dimer(x: f64) -> Vec<Disk> {
    let r = 1.0 / (2.0 * x + 2.0);
    vec![disk(-x * r, 0.0, r), disk(x * r, 0.0, r)]
}

/// Fibrinogen, side-on, as the linear bead model of Adamczyk, Barbasz and Cieśla
/// ("Kinetics of fibrinogen adsorption on hydrophilic substrates", Langmuir 26 (2010)
/// 11934, which models the molecule "as a linear chain of touching beads of various
/// size"): 23 touching beads on a line, namely two end beads of diameter 6.7 nm (the D
/// domains), a central bead of diameter 5.3 nm (the E domain) and, on each arm between
/// the centre and an end, 10 beads of diameter 1.5 nm (the coiled coils). Left to right:
/// end bead, 10 arm beads, central bead, 10 arm beads, end bead; this is also the disk
/// order. The chain is 2 * 6.7 + 5.3 + 20 * 1.5 = 48.7 nm long (the molecule is usually
/// quoted as about 45 nm long) and, being straight, its enclosing diameter is its length, so
/// every size is divided by 48.7 nm.
///
/// The bead sizes and their order are those of the thesis code (`_generate_fibrinogen`:
/// radii 3.35, 2.65 and 0.75, normalised by the total length) and of RSA3D's `Fibrinogen`
/// shape (default attributes "6.7 5.3 1.5 10", the same proportions).
fn fibrinogen() -> Vec<Disk> {
    const LENGTH: f64 = 2.0 * 6.7 + 5.3 + 20.0 * 1.5;
    let end = 6.7 / 2.0 / LENGTH;
    let middle = 5.3 / 2.0 / LENGTH;
    let arm = 1.5 / 2.0 / LENGTH;
    let mut disks = Vec::with_capacity(23);
    // Built outwards from the central bead so that the chain is symmetric by construction.
    let mut left = Vec::with_capacity(11);
    let mut right = Vec::with_capacity(11);
    let mut reach = middle;
    for _ in 0..10 {
        let x = reach + arm;
        left.push(disk(-x, 0.0, arm));
        right.push(disk(x, 0.0, arm));
        reach += 2.0 * arm;
    }
    let x = reach + end;
    left.push(disk(-x, 0.0, end));
    right.push(disk(x, 0.0, end));
    disks.extend(left.into_iter().rev());
    disks.push(disk(0.0, 0.0, middle));
    disks.extend(right);
    disks
}

/// Thesis code `config_1`, "the pseudo-single": one disk of radius 0.5 (the same as `disk`).
fn config1() -> Vec<Disk> {
    vec![disk(0.0, 0.0, 0.5)]
}

/// Thesis code `config_2`, "the basic double OO": two touching disks of radius 0.25
/// (centres 0.5 apart).
fn config2() -> Vec<Disk> {
    vec![disk(0.0, 0.0, 0.25), disk(0.5, 0.0, 0.25)]
}

/// Thesis code `config_3`, "the basic quadruple oooo": a straight chain of four touching
/// disks of radius 0.125.
fn config3() -> Vec<Disk> {
    (0..4)
        .map(|i| disk(0.25 * f64::from(i), 0.0, 0.125))
        .collect()
}

/// Thesis code `config_4`, "the intersecting double": two disks of radius 0.4 whose centres
/// are 0.2 apart (a dimer with x = 0.25).
fn config4() -> Vec<Disk> {
    vec![disk(0.0, 0.0, 0.4), disk(0.2, 0.0, 0.4)]
}

/// Thesis code `config_5`, "the size-difference double": a disk of radius 0.3 and a
/// touching disk of radius 0.1 (centres 0.4 apart). This is the one configuration whose
/// enclosing diameter is not 1 (it is 0.8) in the thesis code; it is scaled by 1.25 here,
/// to radii 0.375 and 0.125 with centres 0.5 apart, like every builtin. Coverage is scale
/// free, so only the absolute number of shapes in a world of given cells changes.
fn config5() -> Vec<Disk> {
    vec![disk(0.0, 0.0, 0.375), disk(0.5, 0.0, 0.125)]
}

/// Thesis code `config_6`, "the end-chain": two end disks of radius 0.125 joined by a
/// straight chain of four touching disks of radius 0.0625 (centres at 0, 3/16, 5/16, 7/16,
/// 9/16 and 3/4; all neighbours touch).
fn config6() -> Vec<Disk> {
    let small = 0.0625;
    vec![
        disk(0.0, 0.0, 0.125),
        disk(3.0 * small, 0.0, small),
        disk(5.0 * small, 0.0, small),
        disk(7.0 * small, 0.0, small),
        disk(9.0 * small, 0.0, small),
        disk(0.75, 0.0, 0.125),
    ]
}

/// Thesis code `config_7`, "the middle 3-ball": a disk of radius 0.25 with a disk of radius
/// 0.125 touching it on each side, in a straight line.
fn config7() -> Vec<Disk> {
    vec![
        disk(-0.375, 0.0, 0.125),
        disk(0.0, 0.0, 0.25),
        disk(0.375, 0.0, 0.125),
    ]
}
