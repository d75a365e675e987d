//! `polyrsa draw`: a packing as the thesis drew it (figures 2.2, 3.2-3.7 and 4.6): placed
//! figures with each disk drawn, their periodic images across the edges in a second colour, the
//! neighbour-grid cells, the voxels as translucent squares (darker where several angle ranges
//! share a position) and, for one iteration, its candidates and what rejected them.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::colour;
use super::snapshot::{self, Fate, Snapshot};
use super::{pixel_box, save_all, DrawResult, Format, Picture, Written};
use crate::backend::{Figure, Voxel};
use crate::config::Boundary;
use crate::error::{short_number, Error, Result};
use crate::results::{self, ResultsFile};
use crate::shape::Disk;

/// What one picture of a packing shows.
#[derive(Clone, Debug)]
pub struct Scene {
    pub title: String,
    pub disks: Vec<Disk>,
    pub enclosing_radius: f64,
    pub world: [f64; 2],
    /// a periodic world shows its figures' images across the edges; a free or walled box shows
    /// its edge instead, and nothing wraps around it
    pub periodic: bool,
    pub cell_size: f64,
    /// the part of the world drawn: x0, y0, x1, y1
    pub window: [f64; 4],
    pub show_cells: bool,
    pub bounding_circles: bool,
    /// figures placed before (red; their periodic images green)
    pub placed: Vec<Figure>,
    /// this iteration's new figures or candidates (blue, images too)
    pub new: Vec<Figure>,
    /// candidates rejected by stage B (grey outlines)
    pub rejected_existing: Vec<Figure>,
    /// candidates rejected by stage C (orange outlines)
    pub rejected_new: Vec<Figure>,
    pub voxels: Vec<Voxel>,
    pub voxel_side: f64,
    pub voxel_angle: f64,
    pub angle_range: f64,
    pub width: u32,
}

const LEGEND_WIDTH: u32 = 215;
const X_LABEL_AREA: u32 = 42;
const Y_LABEL_AREA: u32 = 52;
const MARGIN: u32 = 8;
/// room for the disks that spill over the plot's right edge, which is covered after drawing
const RIGHT_MARGIN: u32 = 30;
const TITLE_HEIGHT: u32 = 30;

impl Scene {
    fn aspect(&self) -> f64 {
        let [x0, y0, x1, y1] = self.window;
        (y1 - y0) / (x1 - x0)
    }

    fn height_for(&self, width: u32, legend: bool) -> u32 {
        let chart_width = width.saturating_sub(if legend { LEGEND_WIDTH } else { 0 });
        let plot_width = chart_width.saturating_sub(Y_LABEL_AREA + MARGIN + RIGHT_MARGIN) as f64;
        let height =
            TITLE_HEIGHT + X_LABEL_AREA + 2 * MARGIN + (plot_width * self.aspect()).round() as u32;
        height.clamp(200, 8000)
    }

    /// The legend lines this scene needs; `detailed` adds the sizes (a montage's shared legend
    /// has none).
    fn legend(&self, detailed: bool) -> Vec<(LegendMark, String)> {
        let mut lines = Vec::new();
        if !self.placed.is_empty() {
            lines.push((
                LegendMark::Disk(colour::PLACED),
                "placed figures".to_string(),
            ));
            if self.periodic {
                lines.push((
                    LegendMark::Disk(colour::IMAGE),
                    "periodic images".to_string(),
                ));
            }
        }
        if !self.new.is_empty() {
            lines.push((
                LegendMark::Disk(colour::NEW),
                "new figures (and images)".to_string(),
            ));
        }
        if !self.rejected_existing.is_empty() {
            lines.push((
                LegendMark::Ring(colour::REJECTED_EXISTING),
                "rejected vs existing (B)".to_string(),
            ));
        }
        if !self.rejected_new.is_empty() {
            lines.push((
                LegendMark::Ring(colour::REJECTED_NEW),
                "rejected vs new (C)".to_string(),
            ));
        }
        if self.show_cells {
            lines.push((
                LegendMark::Square(colour::CELL, false),
                format!("cells (side {})", short(self.cell_size)),
            ));
        }
        if !self.voxels.is_empty() {
            if detailed {
                lines.push((
                    LegendMark::Square(colour::VOXEL, true),
                    format!(
                        "{} voxels, side {}",
                        self.voxels.len(),
                        short(self.voxel_side)
                    ),
                ));
                lines.push((
                    LegendMark::None,
                    format!(
                        "  angle side {}",
                        angle_text(self.voxel_angle, self.angle_range)
                    ),
                ));
            } else {
                lines.push((
                    LegendMark::Square(colour::VOXEL, true),
                    "voxels (translucent)".to_string(),
                ));
            }
            lines.push((LegendMark::None, "  darker: several angles".to_string()));
        }
        lines
    }
}

fn short(value: f64) -> String {
    let text = format!("{value:.4}");
    text.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// An angle as a fraction of the angle range, e.g. "2π/8".
fn angle_text(angle: f64, range: f64) -> String {
    let parts = (range / angle).round();
    let turns = range / std::f64::consts::TAU;
    let range_text = if (turns - 1.0).abs() < 1e-9 {
        "2π".to_string()
    } else if (turns - 0.5).abs() < 1e-9 {
        "π".to_string()
    } else {
        short(range)
    };
    if parts <= 1.0 {
        range_text
    } else {
        format!("{range_text}/{parts}")
    }
}

#[derive(Clone, Copy, Debug)]
enum LegendMark {
    Disk(RGBColor),
    Ring(RGBColor),
    Square(RGBColor, bool),
    None,
}

/// One scene alone, with its legend on the right.
pub struct ScenePicture(pub Scene);

impl Picture for ScenePicture {
    fn size(&self) -> (u32, u32) {
        (self.0.width, self.0.height_for(self.0.width, true))
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let legend = self.0.legend(true);
        let (chart, side) =
            root.split_horizontally(root.dim_in_pixel().0.saturating_sub(LEGEND_WIDTH));
        let area = draw_scene(&self.0, &chart)?;
        // figures at the window's right edge spill over (plotters does not clip circles):
        // the legend's side is cleared before the legend is drawn
        side.fill(&WHITE)?;
        draw_legend(&side.margin(TITLE_HEIGHT + MARGIN, 0, 4, 4), &legend)?;
        Ok(Some(area))
    }
}

/// Six scenes in a 3x2 grid sharing one legend: the stages of one iteration.
pub struct Montage {
    pub title: String,
    pub scenes: Vec<Scene>,
    pub width: u32,
}

impl Picture for Montage {
    fn size(&self) -> (u32, u32) {
        let panel_width = self.width.saturating_sub(LEGEND_WIDTH) / 3;
        let panel_height = self
            .scenes
            .first()
            .map_or(300, |s| s.height_for(panel_width, false));
        (self.width, 40 + 2 * panel_height)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let body = root.titled(&self.title, ("sans-serif", 22).into_font())?;
        let (grid, side) =
            body.split_horizontally(body.dim_in_pixel().0.saturating_sub(LEGEND_WIDTH));
        let mut first = None;
        for (panel, scene) in grid.split_evenly((2, 3)).iter().zip(&self.scenes) {
            let area = draw_scene(scene, panel)?;
            first.get_or_insert(area);
        }
        let legend = merged_legend(self.scenes.iter().map(|s| s.legend(false)));
        side.fill(&WHITE)?;
        draw_legend(&side.margin(TITLE_HEIGHT + MARGIN, 0, 4, 4), &legend)?;
        Ok(first)
    }
}

/// The scenes' legends merged into one: each entry with the notes under it (a line without a
/// mark belongs to the entry above it: "darker: several angles" to the voxels), in the order
/// one scene lists them, whichever scene brought an entry first.
fn merged_legend(
    legends: impl Iterator<Item = Vec<(LegendMark, String)>>,
) -> Vec<(LegendMark, String)> {
    let mut groups: Vec<Vec<(LegendMark, String)>> = Vec::new();
    for legend in legends {
        let mut lines = legend.into_iter().peekable();
        while let Some(entry) = lines.next() {
            let mut group = vec![entry];
            while let Some(note) = lines.next_if(|(mark, _)| matches!(mark, LegendMark::None)) {
                group.push(note);
            }
            if !groups.iter().any(|g| g[0].1 == group[0].1) {
                groups.push(group);
            }
        }
    }
    groups.sort_by_key(|g| legend_rank(&g[0].1));
    groups.into_iter().flatten().collect()
}

/// Where a legend entry goes: the order of [`Scene::legend`].
fn legend_rank(text: &str) -> usize {
    const ORDER: [&str; 6] = [
        "placed",
        "periodic",
        "new",
        "rejected vs existing",
        "rejected vs new",
        "cells",
    ];
    ORDER
        .iter()
        .position(|start| text.starts_with(start))
        .unwrap_or(ORDER.len())
}

fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    lines: &[(LegendMark, String)],
) -> std::result::Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let font = ("sans-serif", 14).into_font();
    for (row, (mark, text)) in lines.iter().enumerate() {
        let y = 10 + row as i32 * 22;
        match *mark {
            LegendMark::Disk(c) => area.draw(&Circle::new((12, y), 7, c.filled()))?,
            LegendMark::Ring(c) => area.draw(&Circle::new((12, y), 7, c.stroke_width(2)))?,
            LegendMark::Square(c, true) => area.draw(&Rectangle::new(
                [(5, y - 7), (19, y + 7)],
                c.mix(0.35).filled(),
            ))?,
            LegendMark::Square(c, false) => area.draw(&Rectangle::new(
                [(5, y - 7), (19, y + 7)],
                c.stroke_width(1),
            ))?,
            LegendMark::None => {}
        }
        area.draw(&Text::new(text.as_str(), (26, y - 8), font.clone()))?;
    }
    Ok(())
}

/// Draws one scene in `area` (title on top, axes in world length units, equal scales).
/// Returns the data area in the root's pixels.
fn draw_scene<DB: DrawingBackend>(
    scene: &Scene,
    area: &DrawingArea<DB, Shift>,
) -> std::result::Result<super::PixelBox, DrawingAreaErrorKind<DB::ErrorType>> {
    let (title_area, body) = area.split_vertically(TITLE_HEIGHT - 4);
    let (width, height) = body.dim_in_pixel();
    let plot_width = width
        .saturating_sub(Y_LABEL_AREA + MARGIN + RIGHT_MARGIN)
        .max(1) as f64;
    let plot_height = height.saturating_sub(X_LABEL_AREA + 2 * MARGIN).max(1) as f64;
    // equal scales on both axes: the data range follows the pixels the plot got
    let [x0, y0, x1, _] = scene.window;
    let scale = plot_width / (x1 - x0);
    let y1 = y0 + plot_height / scale;
    let mut chart = ChartBuilder::on(&body)
        .margin(MARGIN)
        .margin_right(RIGHT_MARGIN)
        .x_label_area_size(X_LABEL_AREA)
        .y_label_area_size(Y_LABEL_AREA)
        .build_cartesian_2d(x0..x1, y0..y1)?;
    let plot = chart.plotting_area();
    let [wx, wy] = scene.world;
    let outside = RGBColor(235, 235, 235);
    // the world's edge, where it ends inside the window (a free or walled box's window starts
    // before 0 too: its shapes may reach past the edge)
    if x1 > wx {
        plot.draw(&Rectangle::new([(wx, y0), (x1, y1)], outside.filled()))?;
    }
    if y1 > wy {
        plot.draw(&Rectangle::new([(x0, wy), (x1, y1)], outside.filled()))?;
    }
    if x0 < 0.0 {
        plot.draw(&Rectangle::new([(x0, y0), (0.0, y1)], outside.filled()))?;
    }
    if y0 < 0.0 {
        plot.draw(&Rectangle::new([(x0, y0), (x1, 0.0)], outside.filled()))?;
    }

    if !scene.voxels.is_empty() {
        // voxels of different angle ranges at one position stack up: draw each position once,
        // with the opacity of that many translucent layers
        let side = scene.voxel_side;
        let mut stacks: HashMap<(i64, i64), u32> = HashMap::new();
        for v in &scene.voxels {
            *stacks
                .entry(((v.x / side).round() as i64, (v.y / side).round() as i64))
                .or_default() += 1;
        }
        let mut stacks: Vec<_> = stacks.into_iter().collect();
        stacks.sort_unstable();
        for ((i, j), count) in stacks {
            let (vx, vy) = (i as f64 * side, j as f64 * side);
            if vx > x1 || vy > y1 || vx + side < x0 || vy + side < y0 {
                continue;
            }
            let opacity = 1.0 - 0.78f64.powi(count as i32);
            plot.draw(&Rectangle::new(
                [(vx, vy), (vx + side, vy + side)],
                colour::VOXEL.mix(opacity).filled(),
            ))?;
        }
    }
    if scene.show_cells {
        let c = scene.cell_size;
        let style = colour::CELL.stroke_width(1);
        let first = (x0 / c).floor().max(0.0) as i64;
        let last = (x1.min(wx) / c).ceil() as i64;
        for k in first..=last {
            let x = k as f64 * c;
            plot.draw(&PathElement::new(
                vec![(x, y0.max(0.0)), (x, y1.min(wy))],
                style,
            ))?;
        }
        let first = (y0 / c).floor().max(0.0) as i64;
        let last = (y1.min(wy) / c).ceil() as i64;
        for k in first..=last {
            let y = k as f64 * c;
            plot.draw(&PathElement::new(
                vec![(x0.max(0.0), y), (x1.min(wx), y)],
                style,
            ))?;
        }
    }

    let window = [x0, y0, x1, y1];
    let draw_set = |figures: &[Figure],
                    fill: Option<(RGBColor, RGBColor)>,
                    edge: RGBColor,
                    image: Option<(RGBColor, RGBColor)>| {
        // a free or walled box has no images: each figure once, where it is
        let shifts = match scene.periodic {
            true => &SHIFTS[..],
            false => &SHIFTS[..1],
        };
        for f in figures {
            for &(sx, sy) in shifts {
                let (cx, cy) = (f.x + sx * wx, f.y + sy * wy);
                let r = scene.enclosing_radius;
                if cx + r < window[0]
                    || cx - r > window[2]
                    || cy + r < window[1]
                    || cy - r > window[3]
                {
                    continue;
                }
                let is_image = sx != 0.0 || sy != 0.0;
                let (body, rim) = match (fill, image, is_image) {
                    (Some(_), Some(image), true) => (Some(image.0), image.1),
                    (Some(own), _, _) => (Some(own.0), own.1),
                    (None, _, _) => (None, edge),
                };
                let moved = Figure {
                    x: cx,
                    y: cy,
                    angle: f.angle,
                };
                for (dx, dy, dr) in disk_positions(&scene.disks, &moved) {
                    // a disk narrower than a pixel is one pixel, as opaque as the disk covers
                    // it (its true size in ink): a circle of radius 1 is three pixels wide,
                    // and fibrinogen's small disks made a solid square of them
                    let pixels = dr * scale;
                    if pixels < 1.0 {
                        let ink = (std::f64::consts::PI * pixels * pixels).min(1.0);
                        plot.draw(&Pixel::new((dx, dy), body.unwrap_or(rim).mix(ink).filled()))?;
                        continue;
                    }
                    if dr * scale > HUGE_RADIUS_PIXELS {
                        let rim_style = rim.filled();
                        let fill = body.map(|body| body.filled());
                        huge_disk(plot, (dx, dy), dr, fill, rim_style, window, scale)?;
                        continue;
                    }
                    let radius = (dr * scale).round().max(1.0) as i32;
                    match body {
                        Some(body) => {
                            plot.draw(&Circle::new((dx, dy), radius, body.filled()))?;
                            if radius >= 5 {
                                plot.draw(&Circle::new((dx, dy), radius, rim.stroke_width(1)))?;
                            }
                        }
                        None => plot.draw(&Circle::new((dx, dy), radius, rim.stroke_width(1)))?,
                    }
                }
                if scene.bounding_circles && r * scale > HUGE_RADIUS_PIXELS {
                    let rim_style = rim.mix(0.35).filled();
                    huge_disk(plot, (cx, cy), r, None, rim_style, window, scale)?;
                } else if scene.bounding_circles {
                    let radius = (r * scale).round().max(1.0) as i32;
                    plot.draw(&Circle::new(
                        (cx, cy),
                        radius,
                        rim.mix(0.35).stroke_width(1),
                    ))?;
                }
            }
        }
        Ok::<(), DrawingAreaErrorKind<DB::ErrorType>>(())
    };
    draw_set(
        &scene.placed,
        Some((colour::PLACED, colour::PLACED_EDGE)),
        colour::PLACED_EDGE,
        Some((colour::IMAGE, colour::IMAGE_EDGE)),
    )?;
    draw_set(
        &scene.rejected_existing,
        None,
        colour::REJECTED_EXISTING,
        None,
    )?;
    draw_set(&scene.rejected_new, None, colour::REJECTED_NEW, None)?;
    draw_set(
        &scene.new,
        Some((colour::NEW, colour::NEW_EDGE)),
        colour::NEW_EDGE,
        None,
    )?;
    if !scene.periodic {
        // the box's edge over the shapes, which a free box's may cross
        plot.draw(&PathElement::new(
            vec![(0.0, 0.0), (wx, 0.0), (wx, wy), (0.0, wy), (0.0, 0.0)],
            BLACK.stroke_width(2),
        ))?;
    }
    // plotters does not clip circles to the plot: cover what spilled over, then draw the axes
    let inside = pixel_box(plot);
    let (outer_x, outer_y) = body.get_pixel_range();
    let (ox, oy) = (outer_x.start, outer_y.start);
    let (w, h) = (outer_x.end - ox, outer_y.end - oy);
    let (l, t, r, b) = (
        inside.left - ox,
        inside.top - oy,
        inside.right - ox,
        inside.bottom - oy,
    );
    for rect in [
        [(0, 0), (w, t)],
        [(0, b), (w, h)],
        [(0, 0), (l, h)],
        [(r, 0), (w, h)],
    ] {
        body.draw(&Rectangle::new(rect, WHITE.filled()))?;
    }
    title_area.fill(&WHITE)?;
    let (title_width, _) = title_area.dim_in_pixel();
    let title_style = ("sans-serif", 15)
        .into_font()
        .color(&BLACK)
        .pos(Pos::new(HPos::Center, VPos::Center));
    title_area.draw(&Text::new(
        scene.title.as_str(),
        (title_width as i32 / 2, (TITLE_HEIGHT as i32 - 4) / 2),
        title_style,
    ))?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("x (length units)")
        .y_desc("y (length units)")
        .label_style(("sans-serif", 12))
        .axis_desc_style(("sans-serif", 13))
        .x_labels(6)
        .y_labels(6)
        .draw()?;
    Ok(inside)
}

const SHIFTS: [(f64, f64); 9] = [
    (0.0, 0.0),
    (-1.0, -1.0),
    (-1.0, 0.0),
    (-1.0, 1.0),
    (0.0, -1.0),
    (0.0, 1.0),
    (1.0, -1.0),
    (1.0, 0.0),
    (1.0, 1.0),
];

/// World positions and radii of a figure's disks.
pub fn disk_positions(disks: &[Disk], f: &Figure) -> Vec<(f64, f64, f64)> {
    let (s, c) = f.angle.sin_cos();
    disks
        .iter()
        .map(|d| (f.x + d.x * c - d.y * s, f.y + d.x * s + d.y * c, d.r))
        .collect()
}

/// Past this radius in pixels a disk is drawn by [`huge_disk`]: plotters draws a circle in
/// time proportional to its radius whatever part of it shows, and a tiny --window made radii
/// of billions of pixels (`--window 0,0,1e-6,1e-6` never finished).
const HUGE_RADIUS_PIXELS: f64 = 4096.0;

/// The smallest --window side drawn, in lengths: below it the window's pixels approach the
/// spacing of f64 coordinates, and the axes could no longer be labelled.
pub const MIN_WINDOW_SIDE: f64 = 1e-6;

/// Draws the disk of radius `radius` around `centre` clipped to `window` (the plot's data
/// range; `scale` pixels per length) as one rectangle per pixel row: work bounded by the plot's
/// height, not the radius. `fill` fills it; `rim`, a one-pixel ring at its edge, is drawn over.
fn huge_disk<DB: DrawingBackend, C: CoordTranslate<From = (f64, f64)>>(
    plot: &DrawingArea<DB, C>,
    centre: (f64, f64),
    radius: f64,
    fill: Option<ShapeStyle>,
    rim: ShapeStyle,
    window: [f64; 4],
    scale: f64,
) -> std::result::Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let [x0, y0, x1, y1] = window;
    let pixel = 1.0 / scale;
    let rows = ((y1 - y0) * scale).ceil().clamp(0.0, 1e5) as usize;
    // the half-width of the disk of radius `r` at height `dy` from its centre (0 outside)
    let half = |r: f64, dy: f64| (r * r - dy * dy).max(0.0).sqrt();
    for row in 0..rows {
        let bottom = y0 + row as f64 * pixel;
        let top = (bottom + pixel).min(y1);
        let dy = bottom + 0.5 * pixel - centre.1;
        if dy.abs() >= radius {
            continue;
        }
        let (outer, inner) = (half(radius, dy), half(radius - pixel, dy));
        let mut pieces = vec![
            (centre.0 - outer, centre.0 - inner, rim),
            (centre.0 + inner, centre.0 + outer, rim),
        ];
        if let Some(fill) = fill {
            pieces.insert(0, (centre.0 - inner, centre.0 + inner, fill));
        }
        for (left, right, style) in pieces {
            // at least a pixel wide, so that the rim shows where it runs up and down
            let right = right.max(left + pixel);
            let (left, right) = (left.max(x0), right.min(x1));
            if right > left {
                plot.draw(&Rectangle::new([(left, bottom), (right, top)], style))?;
            }
        }
    }
    Ok(())
}

/// A packing folder's results, the chosen run's index and its configuration's geometry.
struct Packing {
    results: ResultsFile,
    index: usize,
    results_path: PathBuf,
}

impl Packing {
    fn open(dir: &Path, seed: Option<u64>) -> Result<Packing> {
        if !dir.is_dir() {
            return Err(Error::Input(format!(
                "{}: not a folder written by `polyrsa run`",
                dir.display()
            )));
        }
        let results_path = dir.join("results.json");
        let results = results::read_results(&results_path)?;
        if results.runs.is_empty() {
            return Err(Error::Input(format!(
                "{}: holds no runs",
                results_path.display()
            )));
        }
        let index = match seed {
            None => 0,
            Some(seed) => results
                .runs
                .iter()
                .position(|r| r.configuration.seed == Some(seed))
                .ok_or_else(|| {
                    Error::Input(format!(
                        "--seed {seed}: {} holds no run with that seed",
                        results_path.display()
                    ))
                })?,
        };
        let run = &results.runs[index];
        let c = &run.configuration;
        if c.fig_radiuses.is_empty() || c.fig_radiuses.len() != c.fig_positions.len() {
            return Err(Error::Input(format!(
                "{}: the configuration's disks are malformed",
                results_path.display()
            )));
        }
        if c.cell_size.is_nan() || c.cell_size <= 0.0 || c.cell_num_world_size.contains(&0) {
            return Err(Error::Input(format!(
                "{}: the world size or cell size is not positive",
                results_path.display()
            )));
        }
        Ok(Packing {
            results,
            index,
            results_path,
        })
    }

    /// How many packings this one's series has and its seed: what results::per_packing names
    /// its files by (results::packing_path's reading of a results.json).
    fn naming(&self) -> (u64, u64) {
        let collectors = self
            .results
            .series
            .as_ref()
            .map_or(self.results.runs.len() as u64, |s| s.collectors);
        let seed = self.results.runs[self.index]
            .configuration
            .seed
            .unwrap_or(self.index as u64);
        (collectors, seed)
    }

    /// The folder of this packing's snapshots in the run folder `dir`.
    fn snapshot_dir(&self, dir: &Path) -> PathBuf {
        let (collectors, seed) = self.naming();
        snapshot::snapshot_dir(dir, collectors, seed)
    }

    /// The pictures of the final packing in `out`, less the extension: named as its packing
    /// file is (packing.png, packing_SEED.png).
    fn picture_stem(&self, out: &Path) -> PathBuf {
        let (collectors, seed) = self.naming();
        results::per_packing(out, "packing", "", collectors, seed)
    }

    fn base_scene(&self, args: &DrawRequest) -> Scene {
        let c = &self.results.runs[self.index].configuration;
        let world = [
            c.cell_num_world_size[0] as f64 * c.cell_size,
            c.cell_num_world_size[1] as f64 * c.cell_size,
        ];
        let disks = c.disks();
        let enclosing_radius = disks
            .iter()
            .map(|d| d.x.hypot(d.y) + d.r)
            .fold(0.0, f64::max);
        let periodic = Boundary::from_name(c.boundary.as_deref()).is_none_or(Boundary::is_periodic);
        // a free box's shapes stick out of it by up to their enclosing radius
        let reach = if periodic { 0.0 } else { enclosing_radius };
        Scene {
            title: String::new(),
            disks,
            enclosing_radius,
            world,
            periodic,
            cell_size: c.cell_size,
            window: args
                .window
                .unwrap_or([-reach, -reach, world[0] + reach, world[1] + reach]),
            show_cells: args.cells,
            bounding_circles: args.bounding_circles,
            placed: Vec::new(),
            new: Vec::new(),
            rejected_existing: Vec::new(),
            rejected_new: Vec::new(),
            voxels: Vec::new(),
            voxel_side: c.cell_size,
            voxel_angle: c.angle_range.unwrap_or(std::f64::consts::TAU),
            angle_range: c.angle_range.unwrap_or(std::f64::consts::TAU),
            width: args.width,
        }
    }
}

/// A whole `polyrsa draw`: which packing, what to show, and the pictures to write.
/// `DrawRequest { dir, ..Default::default() }` is the command with no flags.
#[derive(Clone, Debug)]
pub struct DrawRequest {
    /// folder written by `polyrsa run` (results.json, packing.csv, and snapshots/ for
    /// `iteration`)
    pub dir: PathBuf,
    /// draw the six stages of this iteration (0-based) instead of the final packing (the
    /// thesis's figures 3.2-3.7); needs a run made with snapshots
    pub iteration: Option<u64>,
    /// which packing of a series, by seed; None: the first
    pub seed: Option<u64>,
    /// draw the neighbour-grid cells
    pub cells: bool,
    /// draw each figure's bounding (enclosing) circle
    pub bounding_circles: bool,
    /// draw only this part of the world, [x0, y0, x1, y1] in world length units
    pub window: Option<[f64; 4]>,
    /// width of each picture in pixels (200 to 8000)
    pub width: u32,
    /// output folder; None: DIR/pictures
    pub out: Option<PathBuf>,
    /// file formats to write (at least one)
    pub format: Vec<Format>,
}

impl Default for DrawRequest {
    fn default() -> Self {
        DrawRequest {
            dir: PathBuf::new(),
            iteration: None,
            seed: None,
            cells: false,
            bounding_circles: false,
            window: None,
            width: 800,
            out: None,
            format: vec![Format::Png, Format::Svg],
        }
    }
}

/// `polyrsa draw`: writes the pictures and returns them.
pub fn draw(args: &DrawRequest) -> Result<Vec<Written>> {
    if args.format.is_empty() {
        return Err(Error::Input(
            "--format: name at least one of png, svg".into(),
        ));
    }
    crate::error::check_range("--width", args.width, 200..=8000)?;
    if let Some(window) = args.window {
        let [x0, y0, x1, y1] = window;
        if !(window.iter().all(|v| v.is_finite()) && x1 > x0 && y1 > y0) {
            return Err(Error::Input(format!(
                "--window {x0},{y0},{x1},{y1}: expected X0,Y0,X1,Y1 with X1 > X0 and Y1 > Y0"
            )));
        }
        // (a side written as 1e-6 may come out a rounding below it: 5,5,5.000001,5.000001)
        let smallest = MIN_WINDOW_SIDE * (1.0 - 1e-6);
        if x1 - x0 < smallest || y1 - y0 < smallest {
            return Err(Error::Input(format!(
                "--window {x0},{y0},{x1},{y1}: each side must be at least {MIN_WINDOW_SIDE} \
                 (world length units)"
            )));
        }
    }
    let packing = Packing::open(&args.dir, args.seed)?;
    if let Some([x0, y0, x1, y1]) = args.window {
        // the whole picture's window: the world, and what a free box's shapes stick out of it
        let whole = DrawRequest {
            window: None,
            ..args.clone()
        };
        let [left, bottom, right, top] = packing.base_scene(&whole).window;
        // (+ 0.0: a periodic box's window starts at -0.0)
        let (left, bottom) = (left + 0.0, bottom + 0.0);
        if x1 <= left || x0 >= right || y1 <= bottom || y0 >= top {
            return Err(Error::Input(format!(
                "--window {x0},{y0},{x1},{y1}: outside the packing, which spans \
                 [{}, {}] x [{}, {}]: the picture would be empty",
                short_number(left),
                short_number(right),
                short_number(bottom),
                short_number(top)
            )));
        }
    }
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| args.dir.join("pictures"));
    super::prepare_dir(&out)?;
    match args.iteration {
        None => draw_final(&packing, args, &out),
        Some(iteration) => draw_iteration(&packing, args, &out, iteration),
    }
}

fn draw_final(packing: &Packing, args: &DrawRequest, out: &Path) -> Result<Vec<Written>> {
    let run = &packing.results.runs[packing.index];
    let figures = results::read_packing(&results::packing_path(
        &args.dir,
        &packing.results,
        packing.index,
    ))?;
    let mut scene = packing.base_scene(args);
    let [cx, cy] = run.configuration.cell_num_world_size;
    let s = &run.summary;
    let state = match s.saturated {
        Some(true) => "saturated",
        Some(false) => "not saturated",
        None => "",
    };
    let boundary = match &run.configuration.boundary {
        Some(name) => format!(" ({name} box)"),
        None => String::new(),
    };
    scene.title = format!(
        "{cx}x{cy} cells{boundary}: {} figures, density θ = {:.4}, {state}",
        figures.len(),
        s.density
    );
    // voxels left (a packing stopped before saturation): the last snapshot has them
    let iterations = s.iterations.unwrap_or(run.iterations.len() as u64);
    if iterations > 0 {
        let last = snapshot::snapshot_path(&packing.snapshot_dir(&args.dir), iterations - 1);
        if last.is_file() {
            let snap = snapshot::read_snapshot(&last)?;
            scene.voxels = snap.voxel_positions();
            scene.voxel_side = snap.voxel_side;
            scene.voxel_angle = snap.voxel_angle;
        }
    }
    scene.placed = figures;
    save_all(
        &ScenePicture(scene),
        &packing.picture_stem(out),
        &args.format,
    )
}

/// The snapshots 0..=iteration of a packing, read in order.
fn read_snapshots(dir: &Path, iteration: u64, results_path: &Path) -> Result<Vec<Snapshot>> {
    let mut snapshots = Vec::new();
    for i in 0..=iteration {
        let path = snapshot::snapshot_path(dir, i);
        if !path.is_file() {
            return Err(Error::Input(format!(
                "--iteration {iteration}: {} is missing (the run of {} has {} snapshots; make them with `polyrsa run --snapshots`)",
                path.display(),
                results_path.display(),
                i
            )));
        }
        snapshots.push(snapshot::read_snapshot(&path)?);
    }
    Ok(snapshots)
}

/// Splits each voxel into eight (stage D, the kernels' own split): halved sides.
fn split(voxels: &[Voxel], side: f64, angle: f64, angle_splits: bool) -> Vec<Voxel> {
    let params = crate::kernel::Params {
        voxel_side: side,
        voxel_angle: angle,
        fine_voxels: voxels.len() as u32,
        split_angle: angle_splits as u32,
        ..Default::default()
    };
    crate::kernel::split_voxels(&params, voxels, 0, voxels.len() as u32)
}

fn draw_iteration(
    packing: &Packing,
    args: &DrawRequest,
    out: &Path,
    iteration: u64,
) -> Result<Vec<Written>> {
    // a number past the run's last iteration is said as such, not as a missing snapshot
    let run = &packing.results.runs[packing.index];
    let made = run
        .summary
        .iterations
        .unwrap_or(run.iterations.len() as u64);
    if iteration >= made {
        return Err(Error::Input(format!(
            "--iteration {iteration}: past the last iteration of {}: it made {made} iteration{}, \
             numbered from 0{}",
            packing.results_path.display(),
            if made == 1 { "" } else { "s" },
            match made {
                0 => String::new(),
                n => format!(" (0 to {})", n - 1),
            }
        )));
    }
    let snapshots = read_snapshots(
        &packing.snapshot_dir(&args.dir),
        iteration,
        &packing.results_path,
    )?;
    let (now, before) = snapshots
        .split_last()
        .expect("at least one snapshot was read");
    let base = packing.base_scene(args);
    let placed: Vec<Figure> = before.iter().flat_map(|s| s.placed()).collect();
    let (voxels_before, side_before, angle_before) = match before.last() {
        Some(previous) => (
            previous.voxel_positions(),
            previous.voxel_side,
            previous.voxel_angle,
        ),
        None => {
            let [cx, cy] = now.cells;
            let c = now.cell_size;
            let params = crate::kernel::Params {
                cells_x: cx,
                cells_y: cy,
                cell_size: c,
                ..Default::default()
            };
            let cells = (cx * cy) as usize;
            let voxels = crate::kernel::initial_voxels::<crate::kernel::Double>(&params, cells);
            (voxels, c, now.angle_range)
        }
    };
    let candidates: Vec<(Figure, Fate)> = now.candidate_figures().collect();
    let of = |keep: &dyn Fn(Fate) -> bool| -> Vec<Figure> {
        candidates
            .iter()
            .filter(|(f, fate)| keep(*fate) && f.x >= 0.0)
            .map(|(f, _)| *f)
            .collect()
    };
    let survivors = of(&|fate| fate != Fate::RejectedExisting);
    let new = of(&|fate| fate == Fate::Placed);
    let (after_split, side_split, angle_split) = if now.split {
        // shapes that look the same at every angle never have their angle split
        let angle_splits = now.voxel_angle < angle_before;
        (
            split(&voxels_before, side_before, angle_before, angle_splits),
            side_before / 2.0,
            if angle_splits {
                angle_before / 2.0
            } else {
                angle_before
            },
        )
    } else {
        (voxels_before.clone(), side_before, angle_before)
    };
    let with = |title: String, new: Vec<Figure>, voxels: Vec<Voxel>, side: f64, angle: f64| Scene {
        title,
        placed: placed.clone(),
        new,
        voxels,
        voxel_side: side,
        voxel_angle: angle,
        angle_range: now.angle_range,
        ..base.clone()
    };
    let k = now.added;
    let generated_title = if now.generated_positions {
        format!("A: {k} candidates generated")
    } else {
        format!("A: {k} generated (only B's survivors known)")
    };
    let scenes = vec![
        with(
            format!("before: {} figures", placed.len()),
            Vec::new(),
            voxels_before.clone(),
            side_before,
            angle_before,
        ),
        with(
            generated_title,
            of(&|_| true),
            voxels_before.clone(),
            side_before,
            angle_before,
        ),
        with(
            format!("B: {} survive the existing", survivors.len()),
            survivors,
            voxels_before.clone(),
            side_before,
            angle_before,
        ),
        with(
            format!("C: {} placed", new.len()),
            new.clone(),
            voxels_before,
            side_before,
            angle_before,
        ),
        with(
            if now.split {
                format!("D: split into {} voxels", after_split.len())
            } else {
                "D: no split".to_string()
            },
            new.clone(),
            after_split,
            side_split,
            angle_split,
        ),
        with(
            format!("E: {} voxels left", now.voxels.len()),
            new.clone(),
            now.voxel_positions(),
            now.voxel_side,
            now.voxel_angle,
        ),
    ];
    let mut fates = base.clone();
    fates.title = format!("iteration {iteration}: what became of the {k} candidates");
    fates.placed = placed.clone();
    fates.new = new;
    fates.rejected_existing = of(&|fate| fate == Fate::RejectedExisting);
    fates.rejected_new = of(&|fate| fate == Fate::RejectedNew);

    let prefix = out.join(format!("iteration_{iteration:05}"));
    let mut written = Vec::new();
    let names = [
        "1_before",
        "2_generated",
        "3_rejected_existing",
        "4_rejected_new",
        "5_split",
        "6_rejected_voxels",
    ];
    for (scene, name) in scenes.iter().zip(names) {
        let mut scene = scene.clone();
        scene.title = format!("iteration {iteration}, {}", scene.title);
        written.extend(save_all(
            &ScenePicture(scene),
            &suffixed(&prefix, name),
            &args.format,
        )?);
    }
    written.extend(save_all(
        &ScenePicture(fates),
        &suffixed(&prefix, "candidates"),
        &args.format,
    )?);
    let montage = Montage {
        title: format!("Iteration {iteration}: stages A-E (thesis figures 3.2-3.7)"),
        scenes,
        width: (args.width * 2).max(1000),
    };
    written.extend(save_all(
        &montage,
        &suffixed(&prefix, "stages"),
        &args.format,
    )?);
    Ok(written)
}

fn suffixed(prefix: &Path, name: &str) -> PathBuf {
    let mut path = prefix.as_os_str().to_owned();
    path.push("_");
    path.push(name);
    PathBuf::from(path)
}

/// The command line's `draw`: writes the pictures and names them.
pub fn command(args: &DrawRequest) -> Result<()> {
    for w in draw(args)? {
        crate::say!("wrote {} ({}x{})", w.path.display(), w.size.0, w.size.1);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Issue 26, item 18: in the stages' montage "darker: several angles" sat under "rejected
    /// vs new (C)", an entry a later scene brought: a note stays under its own entry.
    #[test]
    fn a_merged_legend_keeps_each_note_under_its_entry() {
        let line = |mark, text: &str| (mark, text.to_string());
        let before = vec![
            line(LegendMark::Disk(colour::PLACED), "placed figures"),
            line(
                LegendMark::Square(colour::VOXEL, true),
                "voxels (translucent)",
            ),
            line(LegendMark::None, "  darker: several angles"),
        ];
        let later = vec![
            line(LegendMark::Disk(colour::PLACED), "placed figures"),
            line(LegendMark::Disk(colour::NEW), "new figures (and images)"),
            line(
                LegendMark::Ring(colour::REJECTED_NEW),
                "rejected vs new (C)",
            ),
            line(
                LegendMark::Square(colour::VOXEL, true),
                "voxels (translucent)",
            ),
            line(LegendMark::None, "  darker: several angles"),
        ];
        let texts: Vec<String> = merged_legend([before, later].into_iter())
            .into_iter()
            .map(|(_, text)| text)
            .collect();
        assert_eq!(
            texts,
            [
                "placed figures",
                "new figures (and images)",
                "rejected vs new (C)",
                "voxels (translucent)",
                "  darker: several angles"
            ]
        );
    }
}
