//! `polyrsa plot`: from a results.json, the thesis's figure 4.3 (per iteration, the seconds of
//! each stage as stacked bars and the numbers of voxels and figures as lines) and the kinetics
//! (density against dimensionless time, log axis).

use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;

use super::compare::{self, RunData};
use super::{colour, save_all, tick_label, DrawResult, Format, Picture, Ticks, Written};
use crate::error::{Error, Result};
use crate::results;

/// Figure 4.3 for one run.
pub struct IterationsPicture {
    pub run: RunData,
    pub width: u32,
}

impl Picture for IterationsPicture {
    fn size(&self) -> (u32, u32) {
        (self.width, self.width * 5 / 8)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let run = &self.run.record;
        let n = run.iterations.len();
        // each iteration's stages, and what of its time no stage accounts for
        let bars: Vec<[f64; 6]> = run
            .iterations
            .iter()
            .map(|it| {
                let t = compare::timers(it);
                let staged: f64 = t[..5].iter().sum();
                [t[0], t[1], t[2], t[3], t[4], (t[5] - staged).max(0.0)]
            })
            .collect();
        let top = bars
            .iter()
            .map(|b| b.iter().sum::<f64>())
            .fold(0.0, f64::max)
            .max(1e-9);
        let (unit, factor) = if top < 1.0 {
            ("ms", 1000.0)
        } else {
            ("s", 1.0)
        };
        let count_max = run
            .iterations
            .iter()
            .map(|it| it.data.voxel_num.max(it.data.fig_num) as f64)
            .fold(1.0, f64::max);
        let counts = (0.8, count_max * 3.0);
        let count_ticks = Ticks::log(counts.0, counts.1, 10);
        let c = &run.configuration;
        let (body, legend) = root.split_vertically(root.dim_in_pixel().1.saturating_sub(30));
        let mut chart = ChartBuilder::on(&body)
            .caption(
                format!(
                    "Per iteration (cf. thesis figure 4.3): {}x{} cells, K = {}, T = {}, {} figures, total {:.3} s",
                    c.cell_num_world_size[0], c.cell_num_world_size[1], c.added_fig_num,
                    // T as given (0.9) or chosen (1 - 6.4/sqrt(K): 0.9552786404500042)
                    crate::error::short_number(c.voxel_removal_treshold),
                    run.summary.fig_num, run.summary.total_time
                ),
                ("sans-serif", 17),
            )
            .margin(12)
            .x_label_area_size(42)
            .y_label_area_size(65)
            .right_y_label_area_size(70)
            // iterations numbered from 0, as in `draw --iteration`, `--log-iterations` and
            // the snapshot files
            .build_cartesian_2d(-0.5..n as f64 - 0.5, 0.0..top * factor * 1.12)?
            .set_secondary_coord(
                -0.5..n as f64 - 0.5,
                count_ticks.log_axis(counts.0, counts.1),
            );
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(n.clamp(1, 20))
            // iterations are whole: a tick between two (few iterations) is left unlabelled
            // rather than rounded into a second label of the same number
            .x_label_formatter(&|x| {
                let i = x.round();
                if (x - i).abs() < 1e-9 {
                    tick_label(i)
                } else {
                    String::new()
                }
            })
            .y_label_formatter(&|y| tick_label(*y))
            .x_desc(match c.pipeline.as_deref() {
                // its split runs inside the voxel rejection, so D has no time of its own
                Some("device") => {
                    "iteration (numbered from 0); device pipeline: the split D is fused into \
                     stage E, its time counted in E"
                }
                _ => "iteration (numbered from 0)",
            })
            .y_desc(format!("time in the iteration ({unit}), stacked by stage"))
            .label_style(("sans-serif", 12))
            .axis_desc_style(("sans-serif", 13))
            // a few light lines per label on the linear axis (a log axis has its own, Ticks)
            .y_max_light_lines(4)
            .light_line_style(RGBColor(238, 238, 238))
            .draw()?;
        chart
            .configure_secondary_axes()
            .y_desc("number of voxels, figures (log scale)")
            .y_label_formatter(&|v| count_ticks.label(*v))
            .label_style(("sans-serif", 12))
            .axis_desc_style(("sans-serif", 13))
            .draw()?;
        for (i, bar) in bars.iter().enumerate() {
            let x = i as f64;
            let mut bottom = 0.0;
            for (k, &t) in bar.iter().enumerate() {
                let t = t * factor;
                chart.draw_series(std::iter::once(Rectangle::new(
                    [(x - 0.38, bottom), (x + 0.38, bottom + t)],
                    colour::STAGES[k].filled(),
                )))?;
                bottom += t;
            }
        }
        let lines = [
            (
                "voxels (right axis)",
                RGBColor(20, 20, 20),
                run.iterations
                    .iter()
                    .map(|it| it.data.voxel_num as f64)
                    .collect::<Vec<_>>(),
            ),
            (
                "figures (right axis)",
                RGBColor(200, 30, 120),
                run.iterations
                    .iter()
                    .map(|it| it.data.fig_num as f64)
                    .collect(),
            ),
        ];
        for (label, c, values) in lines {
            let points: Vec<(f64, f64)> = values
                .iter()
                .enumerate()
                .map(|(i, &v)| (i as f64, v.max(0.8)))
                .collect();
            let line =
                chart.draw_secondary_series(LineSeries::new(points.clone(), c.stroke_width(2)))?;
            super::legend_line(line, label, c);
            chart
                .draw_secondary_series(points.into_iter().map(|p| Circle::new(p, 3, c.filled())))?;
        }
        super::draw_legend_box(&mut chart, SeriesLabelPosition::UpperLeft)?;
        compare::stage_legend(&legend)?;
        Ok(Some(super::pixel_box(chart.plotting_area())))
    }
}

/// One kinetics curve: (dimensionless time, density).
#[derive(Clone, Debug)]
pub struct Kinetics {
    pub label: String,
    pub points: Vec<(f64, f64)>,
}

/// Density against dimensionless time, one line per run.
pub struct DensityPicture {
    pub curves: Vec<Kinetics>,
    pub title: String,
    pub width: u32,
}

impl Picture for DensityPicture {
    fn size(&self) -> (u32, u32) {
        (self.width, self.width * 5 / 8)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let all = self.curves.iter().flat_map(|c| &c.points);
        let t_min = all
            .clone()
            .map(|p| p.0)
            .filter(|&t| t > 0.0)
            .fold(f64::INFINITY, f64::min);
        let t_max = all.clone().map(|p| p.0).fold(0.0, f64::max);
        let d_max = all.map(|p| p.1).fold(0.0, f64::max);
        let (t_min, t_max) = if t_min.is_finite() {
            (t_min, t_max.max(t_min * 10.0))
        } else {
            (1e-3, 1.0)
        };
        let times = (t_min / 1.5, t_max * 1.5);
        let time_ticks = Ticks::log(times.0, times.1, 10);
        let mut chart = ChartBuilder::on(root)
            .caption(self.title.as_str(), ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(65)
            .build_cartesian_2d(
                time_ticks.log_axis(times.0, times.1),
                0.0..(d_max * 1.1).max(1e-3),
            )?;
        chart
            .configure_mesh()
            .x_desc("dimensionless time t (attempts x shape area / world area, log scale)")
            .y_desc("density θ (covered fraction)")
            .x_label_formatter(&|t| time_ticks.label(*t))
            .y_label_formatter(&|d| tick_label(*d))
            .label_style(("sans-serif", 12))
            .axis_desc_style(("sans-serif", 13))
            // a few light lines per label on the linear axis (a log axis has its own, Ticks)
            .y_max_light_lines(4)
            .light_line_style(RGBColor(238, 238, 238))
            .draw()?;
        // every curve is drawn; the first LABELLED in colours of their own and named, the
        // others in grey under one legend entry that says how many and which
        const LABELLED: usize = super::LINE_COLOURS.len();
        let grey = RGBColor(170, 170, 170);
        for curve in self.curves.iter().skip(LABELLED) {
            chart.draw_series(LineSeries::new(
                curve.points.iter().copied().filter(|p| p.0 > 0.0),
                grey.stroke_width(1),
            ))?;
        }
        for (i, curve) in self.curves.iter().take(LABELLED).enumerate() {
            let c = super::LINE_COLOURS[i];
            let line = chart.draw_series(LineSeries::new(
                curve.points.iter().copied().filter(|p| p.0 > 0.0),
                c.stroke_width(2),
            ))?;
            super::legend_line(line, curve.label.as_str(), c);
        }
        let name = |c: &Kinetics| c.label.split(':').next().unwrap_or("").to_string();
        let others = match &self.curves[LABELLED.min(self.curves.len())..] {
            [] => None,
            [only] => Some(format!("grey: {}", only.label)),
            [first, .., last] => Some(format!(
                "grey: the other {} ({} to {})",
                self.curves.len() - LABELLED,
                name(first),
                name(last)
            )),
        };
        if let Some(label) = others {
            chart
                .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())?
                .label(label)
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], grey.stroke_width(1))
                });
        }
        super::draw_legend_box(&mut chart, SeriesLabelPosition::UpperLeft)?;
        Ok(Some(super::pixel_box(chart.plotting_area())))
    }
}

/// The per-figure times of a packing.csv with a `time` column, as a kinetics curve thinned to
/// at most about 2000 points.
fn packing_kinetics(path: &Path, run: &RunData) -> Result<Option<Vec<(f64, f64)>>> {
    let c = &run.record.configuration;
    if !path.exists() {
        return Ok(None);
    }
    let Some(times) = crate::results::read_packing_rows(path)?.times else {
        return Ok(None);
    };
    let [cells_x, cells_y] = run.cells();
    let per_figure =
        c.fig_area / (f64::from(cells_x) * f64::from(cells_y)) / (c.cell_size * c.cell_size);
    // an infinite or empty range of densities would leave the chart's axes without an end
    if !(per_figure.is_finite() && per_figure > 0.0) {
        return Err(Error::Input(format!(
            "the kinetics chart of {}: results.json's fig_area {} and cell_size {} give no \
             density (both must be positive and finite)",
            path.display(),
            crate::error::short_number(c.fig_area),
            crate::error::short_number(c.cell_size)
        )));
    }
    let step = (times.len() / 2000).max(1);
    let mut points: Vec<(f64, f64)> = times
        .iter()
        .enumerate()
        .step_by(step)
        .map(|(i, &t)| (t, (i + 1) as f64 * per_figure))
        .collect();
    if let Some(&t) = times.last() {
        points.push((t, times.len() as f64 * per_figure));
    }
    Ok(Some(points))
}

/// A whole `polyrsa plot`: which results.json, which of its runs, and the pictures to write.
/// `PlotRequest { input, ..Default::default() }` is the command with no flags.
#[derive(Clone, Debug)]
pub struct PlotRequest {
    /// results.json, or the folder `polyrsa run` wrote it into (the thesis code's files work too)
    pub input: PathBuf,
    /// which run of the file (0-based) the per-iteration chart shows
    pub run: usize,
    /// output folder; None: the input's folder/pictures
    pub out: Option<PathBuf>,
    /// width of the pictures in pixels (300 to 8000)
    pub width: u32,
    /// file formats to write (at least one)
    pub format: Vec<Format>,
}

impl Default for PlotRequest {
    fn default() -> Self {
        PlotRequest {
            input: PathBuf::new(),
            run: 0,
            out: None,
            width: 900,
            format: vec![Format::Png, Format::Svg],
        }
    }
}

/// `polyrsa plot`: writes the pictures and returns them, with notes on what could not be drawn.
pub fn plot(args: &PlotRequest) -> Result<(Vec<Written>, Vec<String>)> {
    if args.format.is_empty() {
        return Err(Error::Input(
            "--format: name at least one of png, svg".into(),
        ));
    }
    crate::error::check_range("--width", args.width, 300..=8000)?;
    let file = if args.input.is_dir() {
        args.input.join("results.json")
    } else {
        args.input.clone()
    };
    let loaded = compare::load(&file)?;
    let runs = loaded.runs();
    let run = runs.get(args.run).ok_or_else(|| {
        Error::Input(format!(
            "--run {}: {} holds {} run(s), numbered from 0",
            args.run,
            file.display(),
            runs.len()
        ))
    })?;
    let folder = file
        .parent()
        .map_or_else(|| PathBuf::from("."), Path::to_path_buf);
    let out = args.out.clone().unwrap_or_else(|| folder.join("pictures"));
    super::prepare_dir(&out)?;
    let mut written = save_all(
        &IterationsPicture {
            run: run.clone(),
            width: args.width,
        },
        &out.join("iterations"),
        &args.format,
    )?;
    let mut notes = loaded.notes.clone();
    let mut curves = Vec::new();
    for (i, r) in runs.iter().enumerate() {
        let packing = results::packing_path(&folder, &loaded.results, i);
        let label = r
            .record
            .configuration
            .seed
            .map_or_else(|| format!("run {i}"), |s| format!("seed {s}"));
        let points = match packing_kinetics(&packing, r)? {
            Some(points) => points,
            None => r
                .times()
                .unwrap_or_default()
                .into_iter()
                .zip(&r.record.iterations)
                .map(|(t, it)| (t, it.data.density))
                .collect(),
        };
        if points.is_empty() {
            notes.push(format!(
                "{}: {label} has no dimensionless time (a thesis-code results.json has none): left out of density.png",
                file.display()
            ));
        } else {
            curves.push(Kinetics {
                label: format!("{label}: θ = {:.4}", r.record.summary.density),
                points,
            });
        }
    }
    if !curves.is_empty() {
        let first = &runs[0].record.configuration;
        let title = format!(
            "Kinetics: density against dimensionless time, {}x{} cells, K = {}",
            first.cell_num_world_size[0], first.cell_num_world_size[1], first.added_fig_num
        );
        written.extend(save_all(
            &DensityPicture {
                curves,
                title,
                width: args.width,
            },
            &out.join("density"),
            &args.format,
        )?);
    }
    Ok((written, notes))
}

pub fn command(args: &PlotRequest) -> Result<()> {
    let (written, notes) = plot(args)?;
    for note in notes {
        crate::tell!("note: {note}");
    }
    for w in written {
        crate::say!("wrote {} ({}x{})", w.path.display(), w.size.0, w.size.1);
    }
    Ok(())
}
