//! `polyrsa bench scale`'s picture: time per shape against shapes, one line per pipeline, both
//! axes logarithmic (a flat line is linear scaling).

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::{save, DrawResult, Format, Picture, Ticks, Written};
use crate::error::Result;

pub struct ScalePicture {
    /// (label, [(shapes, microseconds per shape)])
    pub series: Vec<(String, Vec<(f64, f64)>)>,
}

impl Picture for ScalePicture {
    fn size(&self) -> (u32, u32) {
        (900, 560)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let points = || self.series.iter().flat_map(|(_, p)| p.iter().copied());
        let bound = |f: fn(f64, f64) -> f64, start: f64, pick: fn((f64, f64)) -> f64| {
            points().map(pick).filter(|v| *v > 0.0).fold(start, f)
        };
        let (x_min, x_max) = (
            bound(f64::min, 1e12, |p| p.0),
            bound(f64::max, 1.0, |p| p.0),
        );
        let (y_min, y_max) = (
            bound(f64::min, 1e12, |p| p.1),
            bound(f64::max, 1e-3, |p| p.1),
        );
        let shapes = (x_min.min(x_max) / 2.0, x_max * 2.0);
        let micros = (y_min.min(y_max) / 2.0, y_max * 2.0);
        let (x_ticks, y_ticks) = (
            Ticks::log(shapes.0, shapes.1, 10),
            Ticks::log(micros.0, micros.1, 10),
        );
        let mut chart = ChartBuilder::on(root)
            .caption("Time per shape against shapes", ("sans-serif", 20))
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(70)
            .build_cartesian_2d(
                x_ticks.log_axis(shapes.0, shapes.1),
                y_ticks.log_axis(micros.0, micros.1),
            )?;
        chart
            .configure_mesh()
            .x_desc("shapes in the saturated packing (log scale)")
            .y_desc("microseconds per shape (log scale)")
            .x_label_formatter(&|v| x_ticks.label(*v))
            .y_label_formatter(&|v| y_ticks.label(*v))
            .label_style(("sans-serif", 13))
            .axis_desc_style(("sans-serif", 14))
            .light_line_style(RGBColor(238, 238, 238))
            .draw()?;
        for (i, (label, series)) in self.series.iter().enumerate() {
            let c = super::LINE_COLOURS[i % super::LINE_COLOURS.len()];
            let series: Vec<(f64, f64)> = series
                .iter()
                .copied()
                .filter(|p| p.0 > 0.0 && p.1 > 0.0)
                .collect();
            let line =
                chart.draw_series(LineSeries::new(series.iter().copied(), c.stroke_width(2)))?;
            super::legend_line(line, label.as_str(), c);
            chart.draw_series(series.iter().map(|&p| Circle::new(p, 4, c.filled())))?;
        }
        super::draw_legend_box(&mut chart, SeriesLabelPosition::UpperLeft)?;
        Ok(Some(super::pixel_box(chart.plotting_area())))
    }
}

/// Draws `picture` as PNG to `path`.
pub fn write(picture: &ScalePicture, path: &Path) -> Result<Written> {
    save(picture, path, Format::Png)
}
