//! Tests of the polydisk model: exact union area, exact minimal enclosing circle, centring,
//! the builtin catalogue, parsing and rotational symmetry.

use approx::assert_relative_eq;
use polyrsa::shape::{minimal_enclosing_circle, union_area, Disk, Shape, ShapeError, MAX_DISKS};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use std::f64::consts::PI;

fn disk(x: f64, y: f64, r: f64) -> Disk {
    Disk { x, y, r }
}

/// Area of the lens where two disks overlap (0 < d < r1 + r2, neither inside the other).
fn lens(r1: f64, r2: f64, d: f64) -> f64 {
    let a1 = ((d * d + r1 * r1 - r2 * r2) / (2.0 * d * r1)).acos();
    let a2 = ((d * d + r2 * r2 - r1 * r1) / (2.0 * d * r2)).acos();
    let kite = ((-d + r1 + r2) * (d + r1 - r2) * (d - r1 + r2) * (d + r1 + r2)).sqrt();
    r1 * r1 * a1 + r2 * r2 * a2 - 0.5 * kite
}

/// The lens of two equal disks, the textbook form.
fn equal_lens(r: f64, d: f64) -> f64 {
    2.0 * r * r * (d / (2.0 * r)).acos() - 0.5 * d * (4.0 * r * r - d * d).sqrt()
}

/// F(c) = max_i |c - c_i| + r_i: the radius of the smallest circle centred at c that
/// contains every disk.
fn enclosing_radius_at(disks: &[Disk], x: f64, y: f64) -> f64 {
    disks
        .iter()
        .map(|d| (x - d.x).hypot(y - d.y) + d.r)
        .fold(0.0, f64::max)
}

fn random_disks(rng: &mut StdRng, count: usize) -> Vec<Disk> {
    (0..count)
        .map(|_| {
            disk(
                rng.random_range(-0.8..0.8),
                rng.random_range(-0.8..0.8),
                rng.random_range(0.05..0.5),
            )
        })
        .collect()
}

// ---------------------------------------------------------------------------------------
// Area against closed forms

#[test]
fn area_of_one_disk_is_pi_r_squared() {
    for &(x, y, r) in &[(0.0, 0.0, 1.0), (0.3, -2.0, 0.7), (1e3, -4e3, 0.25)] {
        assert_relative_eq!(
            union_area(&[disk(x, y, r)]),
            PI * r * r,
            max_relative = 1e-12
        );
    }
    assert_eq!(union_area(&[]), 0.0);
}

#[test]
fn area_of_two_equal_overlapping_disks_matches_the_lens_formula() {
    for &d in &[1e-6, 0.1, 0.5, 1.0, 1.5, 1.99, 1.999_999] {
        let r = 1.0;
        let expected = 2.0 * PI * r * r - equal_lens(r, d);
        let area = union_area(&[disk(0.0, 0.0, r), disk(d, 0.0, r)]);
        assert_relative_eq!(area, expected, max_relative = 1e-12);
        // The same pair, rotated and moved away from the origin.
        let (s, c) = 0.7_f64.sin_cos();
        let area = union_area(&[disk(5.0, -3.0, r), disk(5.0 + d * c, -3.0 + d * s, r)]);
        assert_relative_eq!(area, expected, max_relative = 1e-11);
    }
}

#[test]
fn area_of_two_unequal_overlapping_disks_matches_the_lens_formula() {
    for &(r1, r2, d) in &[
        (1.0, 0.5, 0.8),
        (1.0, 0.5, 1.4),
        (0.3, 0.9, 0.7),
        (2.0, 0.1, 1.95),
    ] {
        let expected = PI * (r1 * r1 + r2 * r2) - lens(r1, r2, d);
        let area = union_area(&[disk(0.0, 0.0, r1), disk(0.0, d, r2)]);
        assert_relative_eq!(area, expected, max_relative = 1e-12);
    }
}

#[test]
fn disk_inside_another_adds_nothing() {
    let big = disk(0.0, 0.0, 1.0);
    for small in [
        disk(0.2, 0.1, 0.3),
        disk(0.0, 0.0, 0.5),
        disk(0.5, 0.0, 0.5), // internally tangent
        disk(0.0, -0.75, 0.25),
    ] {
        assert_relative_eq!(union_area(&[big, small]), PI, max_relative = 1e-12);
        assert_relative_eq!(union_area(&[small, big]), PI, max_relative = 1e-12);
    }
}

#[test]
fn tangent_and_disjoint_disks_add_their_areas() {
    let expected = PI * (1.0 + 0.25);
    assert_relative_eq!(
        union_area(&[disk(0.0, 0.0, 1.0), disk(1.5, 0.0, 0.5)]),
        expected,
        max_relative = 1e-12
    );
    assert_relative_eq!(
        union_area(&[disk(0.0, 0.0, 1.0), disk(0.0, 3.0, 0.5)]),
        expected,
        max_relative = 1e-12
    );
}

#[test]
fn duplicate_disks_count_once() {
    let a = disk(0.1, 0.2, 0.4);
    let b = disk(0.5, 0.2, 0.3);
    assert_relative_eq!(union_area(&[a, a, a]), PI * 0.16, max_relative = 1e-12);
    let pair = union_area(&[a, b]);
    assert_relative_eq!(union_area(&[a, b, a, b, b]), pair, max_relative = 1e-12);
    assert_relative_eq!(
        pair,
        PI * (0.16 + 0.09) - lens(0.4, 0.3, 0.4),
        max_relative = 1e-12
    );
}

#[test]
fn three_disjoint_disks_and_a_chain_match_inclusion_exclusion() {
    let disjoint = [
        disk(0.0, 0.0, 0.5),
        disk(2.0, 0.0, 0.3),
        disk(0.0, 2.0, 0.7),
    ];
    assert_relative_eq!(
        union_area(&disjoint),
        PI * (0.25 + 0.09 + 0.49),
        max_relative = 1e-12
    );
    // A chain: 1-2 and 2-3 overlap, 1-3 do not, so there is no triple region.
    let chain = [
        disk(0.0, 0.0, 0.5),
        disk(0.8, 0.0, 0.4),
        disk(1.5, 0.3, 0.45),
    ];
    let d23 = (0.7_f64).hypot(0.3);
    let expected = PI * (0.25 + 0.16 + 0.2025) - lens(0.5, 0.4, 0.8) - lens(0.4, 0.45, d23);
    assert_relative_eq!(union_area(&chain), expected, max_relative = 1e-12);
}

/// Three equal disks on the corners of an equilateral triangle of side s.
fn triangle(r: f64, s: f64) -> Vec<Disk> {
    let rho = s / 3.0_f64.sqrt();
    (0..3)
        .map(|k| {
            let t = PI / 2.0 + 2.0 * PI * f64::from(k) / 3.0;
            disk(rho * t.cos(), rho * t.sin(), r)
        })
        .collect()
}

#[test]
fn three_pairwise_overlapping_disks_around_a_hole() {
    // sqrt(3) r < s < 2 r: every pair overlaps but no point is in all three, so the union
    // is a ring around an uncovered hole, whose boundary arcs must subtract.
    let (r, s) = (1.0, 1.9);
    let expected = 3.0 * PI - 3.0 * equal_lens(r, s);
    assert_relative_eq!(union_area(&triangle(r, s)), expected, max_relative = 1e-12);
}

#[test]
fn three_mutually_overlapping_disks_match_inclusion_exclusion_with_the_triple_region() {
    // Equal disks on an equilateral triangle of side s with circumradius s / sqrt(3) < r.
    // Circles B and C cross on the line A-O (O the centroid) at distance h = sqrt(r^2 -
    // s^2 / 4) from the midpoint of BC; the crossing nearer A is a corner of the triple
    // region at distance rho = h - s / (2 sqrt 3) from O (when positive). The triple region
    // is the equilateral triangle of circumradius rho plus three circular segments of
    // chord rho sqrt(3), each bulging away from O:
    // T = (3 sqrt(3) / 4) rho^2 + 3 (r^2 / 2) (theta - sin theta), theta = 2 asin(chord / 2r).
    for &(r, s) in &[(1.0_f64, 1.2_f64), (1.0, 0.5), (0.7, 1.0)] {
        let h = (r * r - s * s / 4.0).sqrt();
        let rho = h - s / (2.0 * 3.0_f64.sqrt());
        assert!(rho > 0.0 && s / 3.0_f64.sqrt() < r);
        let chord = rho * 3.0_f64.sqrt();
        let theta = 2.0 * (chord / (2.0 * r)).asin();
        let triple = 0.75 * 3.0_f64.sqrt() * rho * rho + 1.5 * r * r * (theta - theta.sin());
        let expected = 3.0 * PI * r * r - 3.0 * equal_lens(r, s) + triple;
        let disks = triangle(r, s);
        assert_relative_eq!(union_area(&disks), expected, max_relative = 1e-12);
        // The closed form itself, checked independently.
        let (estimate, bound) = polyrsa::check::scanline_area(&disks, 200_000);
        assert!(
            (estimate - expected).abs() < bound,
            "{estimate} vs {expected}"
        );
    }
}

#[test]
fn area_is_accurate_far_from_the_origin() {
    let near = [
        disk(0.0, 0.0, 0.5),
        disk(0.4, 0.3, 0.4),
        disk(-0.2, 0.5, 0.3),
    ];
    let far: Vec<Disk> = near
        .iter()
        .map(|d| disk(d.x + 1e4, d.y - 1e4, d.r))
        .collect();
    assert_relative_eq!(union_area(&far), union_area(&near), max_relative = 1e-10);
}

#[test]
fn tangent_chains_close_exactly() {
    // Tangent neighbours share one point; rounding makes some pairs overlap by ~1e-16,
    // where the two circles' crossing points must coincide or the boundary does not close
    // (an earlier version erred by 1e-8 here). The area is the sum of the disk areas.
    let mut rng = StdRng::seed_from_u64(25);
    for _ in 0..50 {
        let direction: f64 = rng.random_range(0.0..2.0 * PI);
        let (s, c) = direction.sin_cos();
        let mut reach = 0.0;
        let mut disks = Vec::new();
        for _ in 0..rng.random_range(2..20) {
            let r: f64 = rng.random_range(0.01..0.6);
            let t = reach + r;
            disks.push(disk(3.0 + t * c, -1.0 + t * s, r));
            reach = t + r;
        }
        let sum: f64 = disks.iter().map(|d| PI * d.r * d.r).sum();
        assert_relative_eq!(union_area(&disks), sum, max_relative = 1e-13);
    }
}

#[test]
fn area_does_not_depend_on_where_the_shape_is() {
    let mut rng = StdRng::seed_from_u64(8);
    for trial in 0..200 {
        let disks = random_disks(&mut rng, 1 + trial % 12);
        let moved: Vec<Disk> = disks
            .iter()
            .map(|d| disk(d.x + 123.4, d.y - 56.7, d.r))
            .collect();
        assert_relative_eq!(union_area(&moved), union_area(&disks), max_relative = 1e-12);
    }
}

#[test]
fn area_of_bad_input_is_nan_not_a_panic() {
    assert!(union_area(&[disk(f64::NAN, 0.0, 1.0)]).is_nan());
    assert!(union_area(&[disk(0.0, 0.0, -1.0)]).is_nan());
    assert!(union_area(&[disk(0.0, 0.0, f64::INFINITY)]).is_nan());
    assert_eq!(union_area(&[disk(0.0, 0.0, 0.0)]), 0.0);
}

// ---------------------------------------------------------------------------------------
// Area against brute force

#[test]
fn area_matches_scanline_integration_for_random_shapes() {
    let mut rng = StdRng::seed_from_u64(20_240_601);
    for trial in 0..14 {
        let count = 2 + trial % 7; // 2..=8 disks
        let mut disks = random_disks(&mut rng, count);
        if trial % 5 == 4 {
            // Add a duplicate and a disk inside another.
            disks.push(disks[0]);
            let d = disks[1];
            disks.push(disk(d.x + 0.3 * d.r, d.y, 0.5 * d.r));
        }
        let exact = union_area(&disks);
        let (estimate, bound) = polyrsa::check::scanline_area(&disks, 400_000);
        assert!(
            (exact - estimate).abs() < bound,
            "trial {trial}: exact {exact}, scanline {estimate}, bound {bound}"
        );
        assert!(bound < 2e-6 * exact, "the test's own bound is too loose");
    }
}

// ---------------------------------------------------------------------------------------
// Minimal enclosing circle

#[test]
fn enclosing_circle_of_one_disk_is_the_disk() {
    let (x, y, r) = minimal_enclosing_circle(&[disk(0.3, -0.2, 0.7)]);
    assert_relative_eq!(x, 0.3, epsilon = 1e-15);
    assert_relative_eq!(y, -0.2, epsilon = 1e-15);
    assert_relative_eq!(r, 0.7, epsilon = 1e-15);
}

#[test]
fn enclosing_circle_of_two_disks_spans_them_on_their_line() {
    for &(r1, r2, d, angle) in &[
        (0.5, 0.5, 1.0, 0.0),
        (1.0, 0.3, 2.0, 1.0),
        (0.2, 0.6, 0.5, -2.0),
        (0.25, 0.25, 0.5, 0.3),
    ] {
        let (s, c) = f64::sin_cos(angle);
        let a = disk(1.0, 2.0, r1);
        let b = disk(1.0 + d * c, 2.0 + d * s, r2);
        let (x, y, r) = minimal_enclosing_circle(&[a, b]);
        let expected = (d + r1 + r2) / 2.0;
        assert_relative_eq!(r, expected, max_relative = 1e-14);
        // The centre is on the line of centres, R - r1 from the first centre.
        let t = expected - r1;
        assert_relative_eq!(x, a.x + t * c, epsilon = 1e-14);
        assert_relative_eq!(y, a.y + t * s, epsilon = 1e-14);
    }
}

#[test]
fn enclosing_circle_of_a_disk_inside_another_is_the_outer_disk() {
    let outer = disk(0.1, 0.1, 1.0);
    let inner = disk(0.4, 0.0, 0.3);
    for set in [[outer, inner], [inner, outer]] {
        let (x, y, r) = minimal_enclosing_circle(&set);
        assert_relative_eq!(x, 0.1, epsilon = 1e-14);
        assert_relative_eq!(y, 0.1, epsilon = 1e-14);
        assert_relative_eq!(r, 1.0, epsilon = 1e-14);
    }
}

#[test]
fn enclosing_circle_of_an_equilateral_triangle_of_disks() {
    let (r, s) = (0.2, 1.0);
    let (x, y, radius) = minimal_enclosing_circle(&triangle(r, s));
    assert_relative_eq!(radius, s / 3.0_f64.sqrt() + r, max_relative = 1e-14);
    assert!(x.hypot(y) < 1e-14);
    // Unequal radii: the circle is tangent to all three (an Apollonius solution), which a
    // centre at the centroid would not be.
    let disks = [
        disk(0.0, 0.0, 0.3),
        disk(1.0, 0.0, 0.2),
        disk(0.4, 0.9, 0.25),
    ];
    let (x, y, radius) = minimal_enclosing_circle(&disks);
    for d in &disks {
        assert_relative_eq!((x - d.x).hypot(y - d.y) + d.r, radius, max_relative = 1e-13);
    }
}

/// The optimality certificate of a convex minimax problem: c minimises F exactly when the
/// directions from c to the centres of the disks that touch the circle are not all in one
/// open half-plane (0 is in their convex hull).
fn assert_optimal(disks: &[Disk], x: f64, y: f64, radius: f64) {
    let tolerance = 1e-9 * radius;
    let mut angles = Vec::new();
    for d in disks {
        let distance = (d.x - x).hypot(d.y - y);
        if distance + d.r >= radius - tolerance {
            if distance < tolerance {
                return; // a touching disk concentric with the circle contains every disk
            }
            angles.push((d.y - y).atan2(d.x - x));
        }
    }
    assert!(
        angles.len() >= 2,
        "a circle touching one off-centre disk is not minimal"
    );
    angles.sort_by(f64::total_cmp);
    let mut widest_gap = angles[0] + 2.0 * PI - angles[angles.len() - 1];
    for pair in angles.windows(2) {
        widest_gap = widest_gap.max(pair[1] - pair[0]);
    }
    assert!(
        widest_gap <= PI + 1e-6,
        "touching directions leave a gap of {widest_gap}"
    );
}

#[test]
fn enclosing_circle_of_random_shapes_contains_all_and_is_minimal() {
    let mut rng = StdRng::seed_from_u64(7);
    for trial in 0..40 {
        let count = 2 + trial % 9;
        let disks = random_disks(&mut rng, count);
        let (x, y, radius) = minimal_enclosing_circle(&disks);
        for d in &disks {
            assert!((x - d.x).hypot(y - d.y) + d.r <= radius + 1e-12);
        }
        assert_relative_eq!(
            enclosing_radius_at(&disks, x, y),
            radius,
            max_relative = 1e-15
        );
        assert_optimal(&disks, x, y, radius);
        // Brute force: no centre of a coarse grid over the whole shape, nor of a fine grid
        // around the answer, gives a smaller enclosing circle.
        for (half_width, steps) in [(radius, 80), (1e-3 * radius, 40)] {
            for i in 0..=steps {
                for j in 0..=steps {
                    let gx = x - half_width + 2.0 * half_width * i as f64 / steps as f64;
                    let gy = y - half_width + 2.0 * half_width * j as f64 / steps as f64;
                    assert!(enclosing_radius_at(&disks, gx, gy) >= radius - 1e-12);
                }
            }
        }
        // The answer does not depend on the order of the disks.
        let mut reversed = disks.clone();
        reversed.reverse();
        let (rx, ry, rr) = minimal_enclosing_circle(&reversed);
        assert_relative_eq!(rr, radius, max_relative = 1e-12);
        assert!((rx - x).hypot(ry - y) < 1e-9 * radius);
    }
}

#[test]
fn enclosing_circle_of_many_disks() {
    let mut rng = StdRng::seed_from_u64(99);
    let disks = random_disks(&mut rng, MAX_DISKS);
    let (x, y, radius) = minimal_enclosing_circle(&disks);
    assert_relative_eq!(
        enclosing_radius_at(&disks, x, y),
        radius,
        max_relative = 1e-15
    );
    assert_optimal(&disks, x, y, radius);
}

// ---------------------------------------------------------------------------------------
// Shape::new: validation and centring

#[test]
fn new_centres_the_shape_on_its_enclosing_circle() {
    let mut rng = StdRng::seed_from_u64(3);
    for trial in 0..20 {
        let disks: Vec<Disk> = random_disks(&mut rng, 1 + trial % 8)
            .into_iter()
            .map(|d| disk(d.x + 3.0, d.y - 7.0, d.r))
            .collect();
        let (cx, cy, radius) = minimal_enclosing_circle(&disks);
        let shape = Shape::new(disks.clone()).expect("valid shape");
        // Same disks, same order, translated by the circle's centre.
        assert_eq!(shape.disks().len(), disks.len());
        for (moved, original) in shape.disks().iter().zip(&disks) {
            assert_relative_eq!(moved.x, original.x - cx, epsilon = 1e-14);
            assert_relative_eq!(moved.y, original.y - cy, epsilon = 1e-14);
            assert_eq!(moved.r, original.r);
        }
        let (x, y, r) = minimal_enclosing_circle(shape.disks());
        assert!(
            x.hypot(y) < 1e-12 * radius,
            "centre ({x}, {y}) after centring"
        );
        assert_relative_eq!(r, radius, max_relative = 1e-13);
        assert_relative_eq!(shape.enclosing_radius(), radius, max_relative = 1e-13);
        for d in shape.disks() {
            assert!(d.x.hypot(d.y) + d.r <= shape.enclosing_radius());
        }
        assert_relative_eq!(shape.area(), union_area(&disks), max_relative = 1e-12);
    }
}

#[test]
fn new_rejects_invalid_disks_with_messages_naming_the_disk() {
    let message = |disks: Vec<Disk>| Shape::new(disks).unwrap_err().to_string();
    assert!(message(vec![]).contains("at least one disk"));
    assert!(message(vec![disk(0.0, 0.0, 1.0); MAX_DISKS + 1]).contains("at most 64 disks (got 65)"));
    assert_eq!(
        message(vec![disk(0.0, 0.0, 1.0), disk(1.0, 0.0, -1.0)]),
        "disk 2: radius must be > 0 and finite (got -1)"
    );
    assert!(message(vec![disk(0.0, 0.0, 0.0)]).starts_with("disk 1: radius"));
    assert!(message(vec![disk(0.0, 0.0, f64::INFINITY)]).starts_with("disk 1: radius"));
    assert!(message(vec![disk(0.0, 0.0, f64::NAN)]).contains("got NaN"));
    assert_eq!(
        message(vec![
            disk(0.0, 0.0, 1.0),
            disk(0.0, 0.0, 1.0),
            disk(f64::NAN, 0.0, 1.0)
        ]),
        "disk 3: coordinate x must be finite (got NaN)"
    );
    assert!(message(vec![disk(0.0, f64::NEG_INFINITY, 1.0)]).contains("coordinate y"));
    assert!(message(vec![disk(1e300, 0.0, 1.0), disk(-1e300, 0.0, 1e300)]).contains("out of"));
    assert!(matches!(
        Shape::new(vec![disk(0.0, 0.0, 1e-200)]),
        Err(ShapeError::OutOfRange { .. })
    ));
    // The largest allowed shape is fine.
    assert!(Shape::new(vec![disk(0.0, 0.0, 1.0); MAX_DISKS]).is_ok());
}

// ---------------------------------------------------------------------------------------
// The builtin catalogue

#[test]
fn every_builtin_builds_with_unit_enclosing_diameter() {
    let names = Shape::builtin_names();
    for expected in [
        "disk",
        "dimer_x01",
        "dimer_x05",
        "dimer_x09",
        "fibrinogen",
        "config1",
        "config7",
    ] {
        assert!(names.contains(&expected), "{expected} missing");
    }
    assert_eq!(names.len(), 12);
    for name in names {
        let shape = Shape::builtin(name).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_relative_eq!(2.0 * shape.enclosing_radius(), 1.0, epsilon = 1e-12);
        let (x, y, r) = minimal_enclosing_circle(shape.disks());
        assert!(x.hypot(y) < 1e-12, "{name} is not centred");
        assert_relative_eq!(2.0 * r, 1.0, epsilon = 1e-12);
        assert!(
            shape.area() > 0.0 && shape.area() <= PI / 4.0 + 1e-12,
            "{name}"
        );
    }
}

#[test]
fn dimers_have_the_thesis_geometry_and_lens_areas() {
    let shape = Shape::builtin("dimer_x05").unwrap();
    let [a, b] = shape.disks() else {
        panic!("a dimer has two disks");
    };
    assert_relative_eq!(a.r, 1.0 / 3.0, epsilon = 1e-15);
    assert_relative_eq!(b.r, 1.0 / 3.0, epsilon = 1e-15);
    assert_relative_eq!((a.x - b.x).hypot(a.y - b.y), 1.0 / 3.0, epsilon = 1e-15);
    for (name, x) in [("dimer_x01", 0.1), ("dimer_x05", 0.5), ("dimer_x09", 0.9)] {
        let shape = Shape::builtin(name).unwrap();
        let r = 1.0 / (2.0 * x + 2.0);
        let d = 2.0 * x * r;
        assert_relative_eq!(
            shape.area(),
            2.0 * PI * r * r - equal_lens(r, d),
            max_relative = 1e-12
        );
        assert_eq!(shape.rotational_symmetry(), 2, "{name}");
    }
}

#[test]
fn fibrinogen_is_a_straight_chain_of_23_touching_beads() {
    let shape = Shape::builtin("fibrinogen").unwrap();
    let disks = shape.disks();
    assert_eq!(disks.len(), 23);
    let length = 48.7;
    let radii: Vec<f64> = disks.iter().map(|d| d.r * length).collect();
    assert_relative_eq!(radii[0], 3.35, epsilon = 1e-12);
    assert_relative_eq!(radii[22], 3.35, epsilon = 1e-12);
    assert_relative_eq!(radii[11], 2.65, epsilon = 1e-12);
    for (i, r) in radii.iter().enumerate() {
        if ![0, 11, 22].contains(&i) {
            assert_relative_eq!(*r, 0.75, epsilon = 1e-12);
        }
    }
    for pair in disks.windows(2) {
        assert_eq!(pair[0].y, 0.0);
        assert_relative_eq!(
            pair[1].x - pair[0].x,
            pair[0].r + pair[1].r,
            epsilon = 1e-15
        );
    }
    assert_relative_eq!(
        disks[22].x + disks[22].r - (disks[0].x - disks[0].r),
        1.0,
        epsilon = 1e-14
    );
    // Touching disks do not overlap, so the area is the sum of the disk areas.
    let sum: f64 = disks.iter().map(|d| PI * d.r * d.r).sum();
    assert_relative_eq!(shape.area(), sum, max_relative = 1e-12);
    assert_eq!(shape.rotational_symmetry(), 2);
}

#[test]
fn thesis_configurations_have_their_documented_geometry() {
    let radii = |name: &str| -> Vec<f64> {
        Shape::builtin(name)
            .unwrap()
            .disks()
            .iter()
            .map(|d| d.r)
            .collect()
    };
    assert_eq!(radii("config1"), vec![0.5]);
    assert_eq!(radii("config2"), vec![0.25, 0.25]);
    assert_eq!(radii("config3"), vec![0.125; 4]);
    assert_eq!(radii("config4"), vec![0.4, 0.4]);
    assert_eq!(radii("config5"), vec![0.375, 0.125]);
    assert_eq!(
        radii("config6"),
        vec![0.125, 0.0625, 0.0625, 0.0625, 0.0625, 0.125]
    );
    assert_eq!(radii("config7"), vec![0.125, 0.25, 0.125]);
    // config4 is a dimer with x = 0.25.
    let r = 0.4_f64;
    assert_relative_eq!(
        Shape::builtin("config4").unwrap().area(),
        2.0 * PI * r * r - equal_lens(r, 0.2),
        max_relative = 1e-12
    );
    assert_eq!(
        Shape::builtin("config1").unwrap(),
        Shape::builtin("disk").unwrap()
    );
}

#[test]
fn unknown_builtin_lists_the_known_names() {
    let message = Shape::builtin("foo").unwrap_err().to_string();
    assert!(message.starts_with("unknown builtin shape \"foo\" (known: disk, dimer_x01, "));
    assert!(message.contains("fibrinogen") && message.contains("config7)"));
}

// ---------------------------------------------------------------------------------------
// Rotational symmetry

fn ring(count: u32, distance: f64, r: f64) -> Shape {
    let disks = (0..count)
        .map(|k| {
            let t = 0.3 + 2.0 * PI * f64::from(k) / f64::from(count);
            disk(distance * t.cos(), distance * t.sin(), r)
        })
        .collect();
    Shape::new(disks).unwrap()
}

#[test]
fn rotational_symmetry_orders() {
    assert_eq!(Shape::builtin("disk").unwrap().rotational_symmetry(), 0);
    assert_eq!(
        Shape::builtin("dimer_x05").unwrap().rotational_symmetry(),
        2
    );
    assert_eq!(
        Shape::new(triangle(0.3, 0.5))
            .unwrap()
            .rotational_symmetry(),
        3
    );
    assert_eq!(ring(4, 1.0, 0.6).rotational_symmetry(), 4);
    assert_eq!(ring(5, 1.0, 0.3).rotational_symmetry(), 5);
    assert_eq!(ring(6, 1.0, 0.3).rotational_symmetry(), 6);
    assert_eq!(ring(24, 1.0, 0.1).rotational_symmetry(), 12);
    assert_eq!(ring(13, 1.0, 0.1).rotational_symmetry(), 1);
    // Asymmetric: unequal dimer, and a bent trimer.
    assert_eq!(Shape::builtin("config5").unwrap().rotational_symmetry(), 1);
    let bent = vec![
        disk(0.0, 0.0, 0.3),
        disk(0.5, 0.0, 0.3),
        disk(0.5, 0.5, 0.3),
    ];
    assert_eq!(Shape::new(bent).unwrap().rotational_symmetry(), 1);
    // Concentric disks: any angle.
    let concentric = vec![disk(1.0, 1.0, 0.3), disk(1.0, 1.0, 0.5)];
    assert_eq!(Shape::new(concentric).unwrap().rotational_symmetry(), 0);
    // A square of four disks plus one off-centre disk inside one of them: order 1 (the
    // disk set, not only the union, must map onto itself).
    let mut square: Vec<Disk> = ring(4, 1.0, 0.4).disks().to_vec();
    let first = square[0];
    square.push(disk(first.x, first.y, 0.1));
    assert_eq!(Shape::new(square).unwrap().rotational_symmetry(), 1);
}

// ---------------------------------------------------------------------------------------
// Parsing: JSON shape files

#[test]
fn json_example_parses() {
    let text = r#"[
        {"r": 1, "x": -0.5, "y": 0},
        {"x": 0.5, "y": 0, "r": 1}
    ]"#;
    let shape = Shape::from_json(text, "dimer.json").unwrap();
    assert_eq!(shape.disks(), &[disk(-0.5, 0.0, 1.0), disk(0.5, 0.0, 1.0)]);
    assert_relative_eq!(shape.enclosing_radius(), 1.5, epsilon = 1e-15);
    // Centring moves the disks; the file's origin is not kept.
    let moved = Shape::from_json(r#"[{"r":0.5,"x":10,"y":-3}]"#, "one.json").unwrap();
    assert_eq!(moved.disks(), &[disk(0.0, 0.0, 0.5)]);
}

#[test]
fn json_errors_name_the_file_and_line() {
    let error = |text: &str| Shape::from_json(text, "foo.json").unwrap_err().to_string();
    let missing = "[\n  {\"r\": 1, \"x\": 0, \"y\": 0},\n  {\"x\": 1, \"y\": 0}\n]";
    assert_eq!(
        error(missing),
        "shape file foo.json: line 3: missing key \"r\""
    );
    let bad_radius = "[\n  {\"r\": 1, \"x\": 0, \"y\": 0},\n\n  {\"r\": -1, \"x\": 1, \"y\": 0}\n]";
    assert_eq!(
        error(bad_radius),
        "shape file foo.json: line 4: disk 2: radius must be > 0 and finite (got -1)"
    );
    let syntax = "[\n  {\"r\": 1, \"x\": 0 \"y\": 0}\n]";
    assert!(error(syntax).starts_with("shape file foo.json: line 2: expected"));
    let unknown = "[{\"r\": 1, \"x\": 0, \"y\": 0, \"z\": 2}]";
    assert!(error(unknown).contains("line 1: unknown key \"z\""));
    let wrong_type = "[{\"r\": \"big\", \"x\": 0, \"y\": 0}]";
    assert!(error(wrong_type).contains("line 1: invalid type: string \"big\""));
    assert!(error("{\"r\": 1, \"x\": 0, \"y\": 0}").contains("line 1: invalid type: map"));
    assert!(error("[]").contains("shape file foo.json: line 1: a shape needs at least one disk"));
    assert!(error("").contains("shape file foo.json: line 1: EOF"));
    assert!(error("[{\"r\": 1e999, \"x\": 0, \"y\": 0}]").contains("line 1"));
    let many: Vec<String> = (0..70)
        .map(|i| format!("{{\"r\": 1, \"x\": {i}, \"y\": 0}}"))
        .collect();
    let text = format!("[\n{}\n]", many.join(",\n"));
    assert_eq!(
        error(&text),
        "shape file foo.json: line 66: a shape may have at most 64 disks (got 70)"
    );
    // Strings containing brackets and escapes do not confuse the line finder.
    let tricky = "[{\"r\":1,\"x\":0,\"y\":0},\n {\"r\":2,\"x\":0,\"y\":0, \"\\\"[,{\":1}]";
    assert!(error(tricky).contains("line 2: unknown key"));
}

// ---------------------------------------------------------------------------------------
// Parsing: RSA3D attribute strings

#[test]
fn rsa3d_examples_parse() {
    let shape = Shape::from_rsa3d("2 xy -0.5 0 1 0.5 0 1").unwrap();
    assert_eq!(shape.disks(), &[disk(-0.5, 0.0, 1.0), disk(0.5, 0.0, 1.0)]);
    // A trailing area (RSA3D's) is accepted and ignored.
    let with_area = Shape::from_rsa3d("2 xy -0.5 0 1 0.5 0 1 5.5").unwrap();
    assert_eq!(with_area, shape);
    // Polar centres, theta in radians; the same dimer.
    let polar = Shape::from_rsa3d("  2 rt 0.5 3.141592653589793 1\t0.5 0 1 \n").unwrap();
    assert_relative_eq!(polar.disks()[0].x, -0.5, epsilon = 1e-15);
    assert_relative_eq!(polar.disks()[0].y, 0.0, epsilon = 1e-15);
    assert_relative_eq!(polar.disks()[1].x, 0.5, epsilon = 1e-15);
    assert_relative_eq!(polar.area(), shape.area(), max_relative = 1e-14);
    // RSA3D's own documented example: four disks of radius 1.5 on a square.
    let square = Shape::from_rsa3d("4 xy 1 1 1.5 1 -1 1.5 -1 -1 1.5 -1 1 1.5").unwrap();
    assert_eq!(square.rotational_symmetry(), 4);
    assert_relative_eq!(
        square.enclosing_radius(),
        2.0_f64.sqrt() + 1.5,
        epsilon = 1e-14
    );
}

#[test]
fn rsa3d_errors_name_the_flag_and_the_token() {
    let error = |text: &str| Shape::from_rsa3d(text).unwrap_err().to_string();
    assert_eq!(
        error("2 xy -0.5 0 1 0.5 0"),
        "--polydisk: expected 6 numbers after '2 xy' (3 per disk, optionally followed by the \
         area), found 5"
    );
    assert!(error("3 xy 0 0 1 1 0 1 2").contains("expected 9 numbers after '3 xy'"));
    assert!(error("2 xy 0 0 1 1 0 1 2 3").contains("found 8"));
    assert_eq!(
        error("2 ab 0 0 1 1 0 1"),
        "--polydisk: token 2 \"ab\": unknown coordinate format (expected xy or rt)"
    );
    assert_eq!(
        error("2 xy 0 0 1 1 zero 1"),
        "--polydisk: token 7 \"zero\" is not a number"
    );
    assert!(error("1 xy 0 0 1 area").contains("token 6 \"area\" is not a number"));
    assert_eq!(
        error("0 xy"),
        "--polydisk: the number of disks must be at least 1 (got 0)"
    );
    assert!(error("-2 xy 0 0 1 1 0 1").contains("at least 1 (got -2)"));
    assert!(error("two xy 0 0 1").contains("token 1 \"two\": expected the number of disks"));
    assert!(error("1.5 xy 0 0 1").contains("token 1 \"1.5\""));
    assert!(error("").starts_with("--polydisk: empty attribute string"));
    assert!(error("   ").starts_with("--polydisk: empty"));
    assert!(error("2").contains("missing the coordinate format"));
    assert!(error("65 xy").contains("at most 64 disks (got 65)"));
    assert!(error("99999999999999999999 xy").starts_with("--polydisk: token 1"));
    assert!(error("1 xy 0 nan 1").contains("token 4 \"nan\": numbers must be finite"));
    assert!(error("1 xy 0 0 inf").contains("must be finite"));
    assert_eq!(
        error("2 xy 0 0 1 1 0 -1"),
        "--polydisk: disk 2: radius must be > 0 and finite (got -1)"
    );
    assert!(error("1 rt 1 0 0").contains("disk 1: radius"));
}

#[test]
fn garbage_input_never_panics() {
    let mut rng = StdRng::seed_from_u64(11);
    let pieces = [
        "1", "2", "-1", "0", "0.5", "1e308", "-1e308", "xy", "rt", "nan", "inf", "e", "{", "}",
        "[", "]", ",", ":", "\"r\"", "\"x\"", "\"y\"", " ", "\n", "\"", "\\", "\u{e9}",
    ];
    for _ in 0..3000 {
        let length = rng.random_range(0..20);
        let text: String = (0..length)
            .map(|_| pieces[rng.random_range(0..pieces.len())])
            .collect::<Vec<_>>()
            .join(if rng.random_bool(0.5) { " " } else { "" });
        for (result, prefix) in [
            (Shape::from_rsa3d(&text), "--polydisk: "),
            (
                Shape::from_json(&text, "fuzz.json"),
                "shape file fuzz.json: line ",
            ),
        ] {
            match result {
                Ok(shape) => assert!(shape.area() > 0.0 && shape.enclosing_radius() > 0.0),
                Err(error) => assert!(error.to_string().starts_with(prefix), "{error}"),
            }
        }
    }
}

/// Issue 26, item 19: a shape file that writes sqrt(3)/2 as 0.8660254 keeps the 3-fold (and a
/// hexagon the 6-fold) symmetry it describes: within the stated tolerance the shape is made
/// exactly symmetric, moving no disk by more than that; a shape asymmetric beyond it is not.
#[test]
fn rounded_digits_keep_the_symmetry_they_describe() {
    let h = 0.8660254;
    let triangle = vec![disk(1.0, 0.0, 0.6), disk(-0.5, h, 0.6), disk(-0.5, -h, 0.6)];
    let shape = Shape::new(triangle.clone()).unwrap();
    assert_eq!(shape.rotational_symmetry(), 3);
    let exact = Shape::new(vec![
        disk(1.0, 0.0, 0.6),
        disk(-0.5, 0.75f64.sqrt(), 0.6),
        disk(-0.5, -(0.75f64.sqrt()), 0.6),
    ])
    .unwrap();
    for (a, b) in shape.disks().iter().zip(exact.disks()) {
        assert!(
            (a.x - b.x).hypot(a.y - b.y)
                <= polyrsa::shape::SYMMETRY_TOLERANCE * shape.enclosing_radius(),
            "{a:?} against {b:?}"
        );
    }
    // the made-symmetric shape reads back as it is (a state file's resume)
    let again = Shape::from_centred_disks(shape.disks().to_vec()).unwrap();
    assert_eq!(again, shape);
    let hexagon: Vec<Disk> = [
        (1.0, 0.0),
        (0.5, h),
        (-0.5, h),
        (-1.0, 0.0),
        (-0.5, -h),
        (0.5, -h),
    ]
    .iter()
    .map(|&(x, y)| disk(x, y, 0.3))
    .collect();
    assert_eq!(Shape::new(hexagon).unwrap().rotational_symmetry(), 6);
    // off by 1e-3: not symmetric, and not moved
    let mut bent = triangle;
    bent[1].y += 1e-3;
    let shape = Shape::new(bent.clone()).unwrap();
    assert_eq!(shape.rotational_symmetry(), 1);
    let (cx, cy, _) = minimal_enclosing_circle(&bent);
    let moved: Vec<Disk> = bent.iter().map(|d| disk(d.x - cx, d.y - cy, d.r)).collect();
    assert_eq!(shape.disks(), moved.as_slice(), "only centred");
}
