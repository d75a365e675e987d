//! `polyrsa plot`: from a results.json, the thesis's figure 4.3 (per iteration, the seconds of
//! each stage as stacked bars and the numbers of voxels and figures as lines) and the kinetics
//! (density against dimensionless time, log axis).

use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;

use super::compare::{self, RunData};
use super::{colour, save_all, DrawResult, Format, Picture, Written};
use crate::error::{Error, Result};

#[derive(clap::Args, Clone, Debug)]
pub struct PlotArgs {
    /// results.json, or the folder `polyrsa run` wrote it into (the thesis code's files work too)
    pub input: PathBuf,
    /// Which run of the file (0-based) the per-iteration chart shows
    #[arg(long, default_value_t = 0)]
    pub run: usize,
    /// Output folder (default: the input's folder/pictures)
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Width of the pictures in pixels
    #[arg(long, default_value_t = 900, value_parser = clap::value_parser!(u32).range(300..=8000))]
    pub width: u32,
    /// File formats to write
    #[arg(long, value_enum, value_delimiter = ',', default_values_t = [Format::Png, Format::Svg])]
    pub format: Vec<Format>,
}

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
        let run = &self.run;
        let n = run.iterations.len();
        // each iteration's stages, and what of its time no stage accounts for
        let bars: Vec<[f64; 6]> = run
            .iterations
            .iter()
            .map(|it| {
                let t = it.timers;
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
            .map(|it| it.voxel_num.max(it.fig_num))
            .fold(1.0, f64::max);
        let (body, legend) = root.split_vertically(root.dim_in_pixel().1.saturating_sub(30));
        let mut chart = ChartBuilder::on(&body)
            .caption(
                format!(
                    "Per iteration (cf. thesis figure 4.3): {}x{} cells, K = {}, T = {}, {} figures, total {:.3} s",
                    run.cells[0], run.cells[1], run.added, run.threshold, run.fig_num, run.total_time
                ),
                ("sans-serif", 17),
            )
            .margin(12)
            .x_label_area_size(42)
            .y_label_area_size(65)
            .right_y_label_area_size(70)
            .build_cartesian_2d(0.5..n as f64 + 0.5, 0.0..top * factor * 1.12)?
            .set_secondary_coord(0.5..n as f64 + 0.5, (0.8..count_max * 3.0).log_scale());
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(n.clamp(1, 20))
            .x_label_formatter(&|x| format!("{}", x.round() as i64))
            .x_desc("iteration")
            .y_desc(format!("time in the iteration ({unit}), stacked by stage"))
            .label_style(("sans-serif", 12))
            .axis_desc_style(("sans-serif", 13))
            .light_line_style(RGBColor(238, 238, 238))
            .draw()?;
        chart
            .configure_secondary_axes()
            .y_desc("number of voxels, figures (log scale)")
            .y_label_formatter(&|v| format!("{v:.0}"))
            .label_style(("sans-serif", 12))
            .axis_desc_style(("sans-serif", 13))
            .draw()?;
        for (i, bar) in bars.iter().enumerate() {
            let x = (i + 1) as f64;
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
                    .map(|it| it.voxel_num)
                    .collect::<Vec<_>>(),
            ),
            (
                "figures (right axis)",
                RGBColor(200, 30, 120),
                run.iterations.iter().map(|it| it.fig_num).collect(),
            ),
        ];
        for (label, c, values) in lines {
            let points: Vec<(f64, f64)> = values
                .iter()
                .enumerate()
                .map(|(i, &v)| ((i + 1) as f64, v.max(0.8)))
                .collect();
            chart
                .draw_secondary_series(LineSeries::new(points.clone(), c.stroke_width(2)))?
                .label(label)
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2))
                });
            chart
                .draw_secondary_series(points.into_iter().map(|p| Circle::new(p, 3, c.filled())))?;
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.4))
            .label_font(("sans-serif", 13))
            .draw()?;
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
        let mut chart = ChartBuilder::on(root)
            .caption(self.title.as_str(), ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(65)
            .build_cartesian_2d(
                (t_min / 1.5..t_max * 1.5).log_scale(),
                0.0..(d_max * 1.1).max(1e-3),
            )?;
        chart
            .configure_mesh()
            .x_desc("dimensionless time t (attempts x shape area / world area, log scale)")
            .y_desc("density θ (covered fraction)")
            // powers of ten as 1e6, not 1000000.0: the axis spans up to ~20 decades
            .x_label_formatter(&|t| format!("{t:.0e}"))
            .label_style(("sans-serif", 12))
            .axis_desc_style(("sans-serif", 13))
            .light_line_style(RGBColor(238, 238, 238))
            .draw()?;
        for (i, curve) in self.curves.iter().enumerate() {
            let c = super::LINE_COLOURS[i % super::LINE_COLOURS.len()];
            chart
                .draw_series(LineSeries::new(
                    curve.points.iter().copied().filter(|p| p.0 > 0.0),
                    c.stroke_width(2),
                ))?
                .label(curve.label.as_str())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2))
                });
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.4))
            .label_font(("sans-serif", 13))
            .draw()?;
        Ok(Some(super::pixel_box(chart.plotting_area())))
    }
}

/// The per-figure times of a packing.csv with a `time` column, as a kinetics curve thinned to
/// at most about 2000 points.
fn packing_kinetics(path: &Path, run: &RunData) -> Result<Option<Vec<(f64, f64)>>> {
    let Ok(text) = std::fs::read_to_string(path) else {
        return Ok(None);
    };
    let mut lines = text.lines();
    let header = lines.next().unwrap_or("");
    let Some(column) = header.split(',').position(|h| h.trim() == "time") else {
        return Ok(None);
    };
    let per_figure =
        run.fig_area / (run.cells[0] * run.cells[1]) as f64 / (run.cell_size * run.cell_size);
    let mut times = Vec::new();
    for (number, line) in lines.enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let t = line
            .split(',')
            .nth(column)
            .and_then(|s| s.trim().parse::<f64>().ok())
            .ok_or_else(|| {
                Error::Input(format!(
                    "{}: line {}: no time in {line:?}",
                    path.display(),
                    number + 2
                ))
            })?;
        times.push(t);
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

/// `polyrsa plot`: writes the pictures and returns them, with notes on what could not be drawn.
pub fn plot(args: &PlotArgs) -> Result<(Vec<Written>, Vec<String>)> {
    if args.format.is_empty() {
        return Err(Error::Input(
            "--format: name at least one of png, svg".into(),
        ));
    }
    let file = if args.input.is_dir() {
        args.input.join("results.json")
    } else {
        args.input.clone()
    };
    let runs = compare::load(&file)?;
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
    let mut notes = Vec::new();
    let mut curves = Vec::new();
    for (i, r) in runs.iter().enumerate() {
        let packing = if runs.len() == 1 {
            folder.join("packing.csv")
        } else {
            folder.join(format!("packing_{}.csv", r.seed.unwrap_or(i as u64)))
        };
        let label = r
            .seed
            .map_or_else(|| format!("run {i}"), |s| format!("seed {s}"));
        let points = match packing_kinetics(&packing, r)? {
            Some(points) => points,
            None => r
                .iterations
                .iter()
                .filter_map(|it| Some((it.time?, it.density)))
                .collect(),
        };
        if points.is_empty() {
            notes.push(format!(
                "{}: {label} has no dimensionless time (a thesis-code results.json has none): left out of density.png",
                file.display()
            ));
        } else {
            curves.push(Kinetics {
                label: format!("{label}: θ = {:.4}", r.density),
                points,
            });
        }
    }
    if !curves.is_empty() {
        let first = &runs[0];
        let title = format!(
            "Kinetics: density against dimensionless time, {}x{} cells, K = {}",
            first.cells[0], first.cells[1], first.added
        );
        curves.truncate(8);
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

pub fn command(args: &PlotArgs) -> Result<()> {
    let (written, notes) = plot(args)?;
    for note in notes {
        crate::tell!("note: {note}");
    }
    for w in written {
        crate::say!("wrote {} ({}x{})", w.path.display(), w.size.0, w.size.1);
    }
    Ok(())
}
