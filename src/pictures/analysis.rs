//! The pictures of `polyrsa analyze`: theta(t); theta_inf - theta(t) on log-log axes with
//! Feder's law as fitted; g(r) (with the orientational correlation for shapes that have an
//! orientation); the histogram of angles. Log axes are drawn as linear axes of log10 values
//! labelled with the powers of ten, so that one chart type serves all four pictures.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint, Ranged};
use plotters::coord::types::RangedCoordf64;

use super::{save_all, tick_label, DrawResult, Format, Picture, Ticks, Written, LINE_COLOURS};
use crate::analyze::Analysis;
use crate::error::Result;

/// Height in pixels of the strip below a chart that holds its legend.
const LEGEND_STRIP: u32 = 28;

#[derive(Clone, Copy, PartialEq)]
enum Mark {
    Line,
    Dots,
    Bars,
}

struct Series {
    label: String,
    points: Vec<(f64, f64)>,
    mark: Mark,
}

/// A chart of a few series, each axis linear or log10 (the points are then already log10).
struct Chart {
    title: String,
    x_desc: String,
    y_desc: String,
    log_x: bool,
    log_y: bool,
    series: Vec<Series>,
    width: u32,
}

/// A linear plotters axis with the given ticks (plotters' own key points wrapper cannot carry
/// a linear f64 axis into `configure_mesh`).
struct Keyed {
    inner: RangedCoordf64,
    bold: Vec<f64>,
    light: Vec<f64>,
}

impl Ranged for Keyed {
    type ValueType = f64;
    type FormatOption = DefaultFormatting;

    fn range(&self) -> std::ops::Range<f64> {
        self.inner.range()
    }

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        self.inner.map(value, limit)
    }

    fn key_points<Hint: KeyPointHint>(&self, hint: Hint) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            self.light.clone()
        } else {
            self.bold.clone()
        }
    }
}

/// An axis's ticks where the points are plotted: for a log axis the points are log10 values,
/// so the ticks (chosen over the real values by [`Ticks`]) go to their log10 too.
struct Axis {
    ticks: Ticks,
    log: bool,
}

impl Axis {
    fn new(low: f64, high: f64, log: bool) -> Axis {
        let ticks = if log {
            Ticks::log(10f64.powf(low), 10f64.powf(high), 10)
        } else {
            Ticks::linear(low, high, 10)
        };
        Axis { ticks, log }
    }

    fn place(&self, values: &[f64]) -> Vec<f64> {
        values
            .iter()
            .map(|&v| if self.log { v.log10() } else { v })
            .collect()
    }

    fn coord(&self, low: f64, high: f64) -> Keyed {
        Keyed {
            inner: (low..high).into(),
            bold: self.place(&self.ticks.values),
            light: self.place(&self.ticks.light),
        }
    }

    fn label(&self, plotted: f64) -> String {
        let placed = self.place(&self.ticks.values);
        match placed
            .iter()
            .position(|&v| (v - plotted).abs() <= 1e-9 * v.abs().max(1.0))
        {
            Some(i) => self.ticks.labels[i].clone(),
            None => tick_label(if self.log {
                10f64.powf(plotted)
            } else {
                plotted
            }),
        }
    }
}

fn range(values: impl Iterator<Item = f64> + Clone, log: bool, from_zero: bool) -> (f64, f64) {
    let lo = values.clone().fold(f64::INFINITY, f64::min);
    let hi = values.fold(f64::NEG_INFINITY, f64::max);
    if !lo.is_finite() || !hi.is_finite() {
        return (0.0, 1.0);
    }
    let lo = if from_zero && !log { lo.min(0.0) } else { lo };
    let pad = ((hi - lo) * 0.05).max(if log { 0.1 } else { 1e-6 });
    (
        lo - if from_zero && !log && lo == 0.0 {
            0.0
        } else {
            pad
        },
        hi + pad,
    )
}

impl Picture for Chart {
    fn size(&self) -> (u32, u32) {
        (self.width, self.width * 5 / 8)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let all = self.series.iter().flat_map(|s| s.points.iter());
        let bars = self.series.iter().any(|s| s.mark == Mark::Bars);
        let (x0, x1) = range(all.clone().map(|p| p.0), self.log_x, false);
        let (y0, y1) = range(all.map(|p| p.1), self.log_y, bars || !self.log_y);
        let (x_axis, y_axis) = (Axis::new(x0, x1, self.log_x), Axis::new(y0, y1, self.log_y));
        // the legend gets a strip of its own below the chart, so that it covers no data (in a
        // corner it hid theta(t)'s plateau and the angles' bars)
        let (body, strip) =
            root.split_vertically(root.dim_in_pixel().1.saturating_sub(LEGEND_STRIP));
        let mut chart = ChartBuilder::on(&body)
            .caption(self.title.as_str(), ("sans-serif", 18))
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(70)
            .build_cartesian_2d(x_axis.coord(x0, x1), y_axis.coord(y0, y1))?;
        chart
            .configure_mesh()
            .x_desc(self.x_desc.as_str())
            .y_desc(self.y_desc.as_str())
            .x_label_formatter(&|v| x_axis.label(*v))
            .y_label_formatter(&|v| y_axis.label(*v))
            .label_style(("sans-serif", 12))
            .axis_desc_style(("sans-serif", 13))
            .light_line_style(RGBColor(238, 238, 238))
            .draw()?;
        for (i, s) in self.series.iter().enumerate() {
            let c = LINE_COLOURS[i % LINE_COLOURS.len()];
            match s.mark {
                Mark::Line => chart
                    .draw_series(LineSeries::new(s.points.iter().copied(), c.stroke_width(2)))?,
                Mark::Dots => {
                    chart.draw_series(s.points.iter().map(|&p| Circle::new(p, 3, c.filled())))?
                }
                Mark::Bars => {
                    let w = if s.points.len() > 1 {
                        s.points[1].0 - s.points[0].0
                    } else {
                        1.0
                    };
                    chart.draw_series(s.points.iter().map(|&(x, y)| {
                        Rectangle::new(
                            [(x - w * 0.45, y0.max(0.0)), (x + w * 0.45, y)],
                            c.mix(0.7).filled(),
                        )
                    }))?
                }
            };
        }
        // the legend marks what each series draws: a line, a dot, a bar's colour
        let mut x = 70;
        for (i, s) in self.series.iter().enumerate() {
            let c = LINE_COLOURS[i % LINE_COLOURS.len()];
            let y = (LEGEND_STRIP / 2) as i32;
            match s.mark {
                Mark::Line => strip.draw(&PathElement::new(
                    vec![(x, y), (x + 18, y)],
                    c.stroke_width(2),
                ))?,
                Mark::Dots => strip.draw(&Circle::new((x + 9, y), 3, c.filled()))?,
                Mark::Bars => strip.draw(&Rectangle::new(
                    [(x + 2, y - 6), (x + 16, y + 6)],
                    c.mix(0.7).filled(),
                ))?,
            }
            let style = TextStyle::from(("sans-serif", 13).into_font());
            let width = strip
                .estimate_text_size(&s.label, &style)
                .map_or(100, |(w, _)| w as i32);
            strip.draw(&Text::new(
                s.label.as_str(),
                (x + 24, y),
                style.pos(plotters::style::text_anchor::Pos::new(
                    plotters::style::text_anchor::HPos::Left,
                    plotters::style::text_anchor::VPos::Center,
                )),
            ))?;
            x += 24 + width + 24;
        }
        Ok(Some(super::pixel_box(chart.plotting_area())))
    }
}

/// Draws the analysis pictures into `out`: theta_t, approach, g_r and (for shapes with an
/// orientation) angles, each in every format asked for.
pub fn draw(
    analysis: &Analysis,
    out: &Path,
    width: u32,
    formats: &[Format],
) -> Result<Vec<Written>> {
    let file = &analysis.file;
    let time_axis = "dimensionless time t (attempts x shape area / world area)".to_string();
    let curve: Vec<(f64, f64)> = analysis
        .curve
        .iter()
        .filter(|p| p.t > 0.0)
        .map(|p| (p.t.log10(), p.theta.mean))
        .collect();
    let mut written = Vec::new();
    let mut theta = vec![Series {
        label: match file.saturated {
            1 => "one packing".to_string(),
            n => format!("mean of {n} packings"),
        },
        points: curve.clone(),
        mark: Mark::Line,
    }];
    if let Some(k) = &file.kinetics {
        let (a, b) = (k.window[0].log10(), k.window[1].log10());
        theta.push(Series {
            label: format!("fit: theta_inf = {:.5}", k.theta_inf),
            points: (0..=40)
                .map(|i| a + (b - a) * i as f64 / 40.0)
                .map(|x| (x, k.theta_inf - k.amplitude * 10f64.powf(-x / k.d)))
                .collect(),
            mark: Mark::Line,
        });
    }
    written.extend(save_all(
        &Chart {
            title: "Kinetics: packing fraction against time".into(),
            x_desc: time_axis.clone(),
            y_desc: "packing fraction θ(t)".into(),
            log_x: true,
            log_y: false,
            series: theta,
            width,
        },
        &out.join("theta_t"),
        formats,
    )?);

    // the approach to saturation: against the fitted theta_inf, else the mean theta_sat
    let limit = file
        .kinetics
        .as_ref()
        .map(|k| k.theta_inf)
        .or(file.theta.map(|t| t.mean));
    if let Some(limit) = limit {
        let mut series = vec![Series {
            label: "θ_inf - θ(t), mean".into(),
            points: analysis
                .curve
                .iter()
                .filter(|p| p.t > 0.0 && limit - p.theta.mean > 0.0)
                .map(|p| (p.t.log10(), (limit - p.theta.mean).log10()))
                .collect(),
            mark: Mark::Dots,
        }];
        let title = match &file.kinetics {
            Some(k) => {
                let (a, b) = (k.window[0].log10(), k.window[1].log10());
                series.push(Series {
                    label: format!(
                        "A t^(-1/d), d = {:.3}{}",
                        k.d,
                        k.d_se.map_or(String::new(), |se| format!(" ± {se:.3}"))
                    ),
                    points: vec![
                        (a, (k.amplitude * 10f64.powf(-a / k.d)).log10()),
                        (b, (k.amplitude * 10f64.powf(-b / k.d)).log10()),
                    ],
                    mark: Mark::Line,
                });
                "Approach to saturation (Feder's law, fitted window)".to_string()
            }
            None => "Approach to saturation (no fit: see analysis.json)".to_string(),
        };
        written.extend(save_all(
            &Chart {
                title,
                x_desc: time_axis,
                y_desc: "θ_inf - θ(t)".into(),
                log_x: true,
                log_y: true,
                series,
                width,
            },
            &out.join("approach"),
            formats,
        )?);
    }

    let pairs = &analysis.pairs;
    let d = analysis.diameter;
    let mut series = vec![Series {
        label: "g(r)".into(),
        points: (0..pairs.g.len())
            .map(|b| (pairs.r(b) / d, pairs.g[b]))
            .collect(),
        mark: Mark::Line,
    }];
    if let (Some(o), Some(angles)) = (&pairs.orientation, &file.angles) {
        series.push(Series {
            label: format!("<cos({} Δφ)> of the pairs", angles.order),
            points: (0..o.len())
                .filter(|&b| o[b].is_finite())
                .map(|b| (pairs.r(b) / d, o[b]))
                .collect(),
            mark: Mark::Line,
        });
    }
    written.extend(save_all(
        &Chart {
            title: "Pair correlation of the centres".into(),
            x_desc: "r / enclosing diameter".into(),
            y_desc: "g(r)".into(),
            log_x: false,
            log_y: false,
            series,
            width,
        },
        &out.join("g_r"),
        formats,
    )?);

    if !analysis.profile.is_empty() {
        let bulk = file.theta.map(|t| t.mean);
        let mut series = vec![Series {
            label: "θ of the centres at that distance".into(),
            points: analysis
                .profile
                .iter()
                .map(|b| (0.5 * (b.from + b.to) / d, b.theta.mean))
                .collect(),
            mark: Mark::Line,
        }];
        if let Some(theta) = bulk {
            let end = analysis.profile.last().map_or(1.0, |b| b.to / d);
            series.push(Series {
                label: format!("θ of the whole box, {theta:.5}"),
                points: vec![(0.0, theta), (end, theta)],
                mark: Mark::Line,
            });
        }
        written.extend(save_all(
            &Chart {
                title: format!(
                    "Density against the distance to the nearest edge ({} box)",
                    file.boundary.as_deref().unwrap_or("periodic")
                ),
                x_desc: "distance of the centre to the nearest edge / enclosing diameter".into(),
                y_desc: "centres per area x shape area".into(),
                log_x: false,
                log_y: false,
                series,
                width,
            },
            &out.join("density_profile"),
            formats,
        )?);
    }

    if let Some(angles) = &file.angles {
        let total: u64 = angles.counts.iter().sum();
        let expected = total as f64 / angles.counts.len() as f64;
        let step = 360.0 / angles.order as f64 / angles.counts.len() as f64;
        written.extend(save_all(
            &Chart {
                title: format!(
                    "Orientations modulo 360°/{}: χ² = {:.1} on {} d.o.f.",
                    angles.order, angles.chi2, angles.dof
                ),
                x_desc: "angle (degrees)".into(),
                y_desc: "count / uniform expectation".into(),
                log_x: false,
                log_y: false,
                series: vec![Series {
                    label: if angles.uniform {
                        "uniform (|z| < 3)".into()
                    } else {
                        "NOT uniform".into()
                    },
                    points: angles
                        .counts
                        .iter()
                        .enumerate()
                        .map(|(b, &c)| ((b as f64 + 0.5) * step, c as f64 / expected.max(1.0)))
                        .collect(),
                    mark: Mark::Bars,
                }],
                width,
            },
            &out.join("angles"),
            formats,
        )?);
    }
    Ok(written)
}
