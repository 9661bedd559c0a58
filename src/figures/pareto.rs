//! Pareto figure: patterns by occurrence (bars, %) with the cumulative share (line, right
//! axis), and the log-log rank-frequency panel with the fitted exponent.

use super::{CAPTION, FONT, LABEL, PALETTE};
use crate::harvest::{PatternLibrary, View};
use anyhow::{Result, bail};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// Draw the Pareto figure of a library view to `out` (.png or .svg).
pub fn plot(lib: &PatternLibrary, view: View, out: &Path) -> Result<()> {
    if lib.is_empty() {
        bail!("pareto: the pattern library is empty");
    }
    crate::render_to!(out, (1400, 560), draw, lib, view)
}

fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, lib: &PatternLibrary, view: View) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let rows = lib.ranked(view);
    let n = rows.len();
    let what = match view {
        View::Raw => "patterns",
        View::Folded => "patterns, mirrors folded",
        View::Legs => "per-leg patterns",
    };
    let (left, right) = root.split_horizontally(880);
    let top = rows.iter().map(|r| r.percent).fold(0.0, f64::max) * 1.1;
    let mut c = ChartBuilder::on(&left)
        .caption(
            format!(
                "Occurrence of {n} {what} ({} steps{})",
                lib.total_steps(),
                if lib.is_partial() { ", partial" } else { "" }
            ),
            (FONT, CAPTION),
        )
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .right_y_label_area_size(60)
        .build_cartesian_2d(0f64..n as f64, 0f64..top.max(1e-9))?
        .set_secondary_coord(0f64..n as f64, 0f64..100.0);
    c.configure_mesh()
        .x_desc("pattern rank")
        .y_desc("occurrence frequency (%)")
        .label_style((FONT, LABEL))
        .axis_desc_style((FONT, LABEL))
        .disable_x_mesh()
        .draw()?;
    c.configure_secondary_axes()
        .y_desc("cumulative share (%)")
        .label_style((FONT, LABEL))
        .axis_desc_style((FONT, LABEL))
        .draw()?;
    c.draw_series(
        rows.iter()
            .enumerate()
            .map(|(i, r)| Rectangle::new([(i as f64 + 0.1, 0.0), (i as f64 + 0.9, r.percent)], PALETTE[0].filled())),
    )?
    .label("frequency")
    .legend(|(x, y)| Rectangle::new([(x, y - 5), (x + 14, y + 5)], PALETTE[0].filled()));
    c.draw_secondary_series(LineSeries::new(
        rows.iter().enumerate().map(|(i, r)| (i as f64 + 0.5, r.cumulative_percent)),
        PALETTE[1].stroke_width(3),
    ))?
    .label("cumulative")
    .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], PALETTE[1].stroke_width(3)));
    c.configure_series_labels()
        .position(SeriesLabelPosition::MiddleRight)
        .label_font((FONT, LABEL))
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;

    let fit = lib.power_law_fit(view);
    let ymax = rows.first().map_or(1, |r| r.count) as f64 * 1.5;
    let mut c = ChartBuilder::on(&right)
        .caption(
            match fit {
                Some(f) => format!("Rank-frequency: exponent {:.2} (R² {:.2})", f.exponent, f.r_squared),
                None => "Rank-frequency (fit needs 3+ patterns)".to_string(),
            },
            (FONT, CAPTION),
        )
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d((1f64..(n as f64).max(2.0)).log_scale(), (0.8f64..ymax).log_scale())?;
    c.configure_mesh()
        .x_desc("rank (log)")
        .y_desc("occurrences (log)")
        .label_style((FONT, LABEL))
        .axis_desc_style((FONT, LABEL))
        .draw()?;
    c.draw_series(
        rows.iter()
            .enumerate()
            .map(|(i, r)| Circle::new(((i + 1) as f64, r.count as f64), 3, PALETTE[0].filled())),
    )?
    .label("observed")
    .legend(|(x, y)| Circle::new((x + 7, y), 3, PALETTE[0].filled()));
    if let Some(f) = fit {
        let line = (0..=50).map(|j| {
            let r = (n as f64).max(2.0).powf(j as f64 / 50.0);
            (r, (f.intercept - f.exponent * r.ln()).exp())
        });
        c.draw_series(LineSeries::new(line, PALETTE[1].stroke_width(2)))?
            .label(format!("fit ∝ rank^-{:.2}", f.exponent))
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], PALETTE[1].stroke_width(2)));
    }
    c.configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font((FONT, LABEL))
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    Ok(())
}
