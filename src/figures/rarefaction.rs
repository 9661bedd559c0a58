//! Rarefaction figure: expected unique patterns against sample size (control steps, log
//! axis), one curve per source and the pooled library, with the paper's point (214 patterns
//! in about one 1000-step episode) marked.

use super::{CAPTION, FONT, LABEL, PALETTE};
use crate::harvest::PatternLibrary;
use crate::harvest::rarefaction::expected_unique;
use anyhow::{Result, bail};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// The paper's library: 214 patterns in about 1,000 control steps.
pub const PAPER_POINT: (f64, f64) = (1000.0, 214.0);

/// Draw the rarefaction curves of `lib` to `out` (.png or .svg).
pub fn plot(lib: &PatternLibrary, out: &Path) -> Result<()> {
    if lib.is_empty() || lib.is_partial() {
        bail!("rarefaction: the library is empty or partial (its rows do not cover its steps)");
    }
    crate::render_to!(out, (1000, 640), draw, lib)
}

/// One curve: label, control steps per decision, counts.
fn curves(lib: &PatternLibrary) -> Vec<(String, u64, Vec<u64>)> {
    let mut v: Vec<(String, u64, Vec<u64>)> = lib
        .sources()
        .values()
        .map(|s| (s.path.clone(), s.action_repeat.unwrap_or(1) as u64, lib.counts_of(Some(&s.id))))
        .filter(|c| !c.2.is_empty())
        .collect();
    if v.len() != 1 {
        let repeat = v.first().map_or(1, |c| c.1);
        v.insert(0, ("pooled".into(), repeat, lib.counts_of(None)));
    }
    v
}

fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, lib: &PatternLibrary) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let cs = curves(lib);
    let xmax = cs.iter().map(|(_, r, c)| r * c.iter().sum::<u64>()).max().unwrap_or(1) as f64;
    let ymax = (lib.len() as f64).max(PAPER_POINT.1) * 1.15;
    let mut c = ChartBuilder::on(root)
        .caption("Unique patterns against sample size (rarefaction)", (FONT, CAPTION))
        .margin(14)
        .x_label_area_size(45)
        .y_label_area_size(60)
        .build_cartesian_2d((1f64..xmax.max(PAPER_POINT.0 * 2.0)).log_scale(), 0f64..ymax)?;
    c.configure_mesh()
        .x_label_formatter(&|x| format!("{x:.0}"))
        .y_label_formatter(&|y| format!("{y:.0}"))
        .x_desc("control steps sampled (log)")
        .y_desc("expected unique patterns")
        .label_style((FONT, LABEL))
        .axis_desc_style((FONT, LABEL))
        .draw()?;
    for (i, (name, repeat, counts)) in cs.iter().enumerate() {
        let decisions: u64 = counts.iter().sum();
        // 48 log-spaced sample sizes, each in whole decisions.
        let pts: Vec<(f64, f64)> = (0..=48)
            .map(|k| ((decisions as f64).powf(k as f64 / 48.0).round() as u64).max(1))
            .map(|n| ((n * repeat) as f64, expected_unique(counts, n)))
            .collect();
        let color = PALETTE[i % PALETTE.len()];
        let width = if name == "pooled" { 4 } else { 2 };
        c.draw_series(LineSeries::new(pts, color.stroke_width(width)))?
            .label(name.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(width)));
    }
    c.draw_series(std::iter::once(Circle::new(PAPER_POINT, 8, BLACK.filled())))?
        .label("paper: 214 patterns in ~1000 steps")
        .legend(|(x, y)| Circle::new((x + 10, y), 5, BLACK.filled()));
    c.configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .label_font((FONT, LABEL))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()?;
    Ok(())
}
