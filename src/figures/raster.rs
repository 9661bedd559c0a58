//! Muscle-activation raster: one row per muscle (named), one column per decision, the actor's
//! output in grey scale (black = 1), as the paper's black-and-white pattern figure; optionally
//! binarized, with a strip of pattern IDs (rank in a library) underneath.

use super::episode::Trace;
use super::{CAPTION, FONT, LABEL};
use crate::harvest::{PatternLibrary, binarize};
use anyhow::{Result, bail};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// Raster options.
#[derive(Debug, Clone, Default)]
pub struct RasterOptions {
    /// Show the outputs binarized at this threshold instead of grey levels.
    pub binary: Option<f32>,
    /// At most this many decisions (from the start).
    pub max_steps: Option<usize>,
}

/// Draw the raster of a traced episode; with `library`, a strip of each step's pattern rank.
pub fn plot(trace: &Trace, library: Option<&PatternLibrary>, opts: &RasterOptions, out: &Path) -> Result<()> {
    if trace.outputs.is_empty() {
        bail!("raster: the episode has no steps");
    }
    crate::render_to!(out, (1400, 620), draw, trace, library, opts)
}

fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, t: &Trace, lib: Option<&PatternLibrary>, o: &RasterOptions) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let n = t.outputs.len().min(o.max_steps.unwrap_or(usize::MAX));
    let m = t.outputs[0].len();
    let (main, strip) = if lib.is_some() {
        root.split_vertically(540)
    } else {
        (root.clone(), root.clone())
    };
    let mut c = ChartBuilder::on(&main)
        .caption(
            format!(
                "Muscle activations along an episode ({}{})",
                if o.binary.is_some() {
                    "binarized"
                } else {
                    "actor outputs, black = 1"
                },
                t.distance.map(|d| format!(", {d:.2} m")).unwrap_or_default()
            ),
            (FONT, CAPTION),
        )
        .margin(12)
        .x_label_area_size(if lib.is_some() { 10 } else { 45 })
        .y_label_area_size(110)
        // `(0..m - 1).into_segmented()` has exactly m rows (its last segment closes the range).
        .build_cartesian_2d(0f64..n as f64, (0..m - 1).into_segmented())?;
    let names = t.names.clone();
    c.configure_mesh()
        .disable_mesh()
        .x_desc(if lib.is_some() { "" } else { "decision step" })
        .y_labels(m)
        .y_label_formatter(&move |y| match y {
            // Row 0 (first muscle) on top.
            SegmentValue::CenterOf(i) if *i < m => names.get(m - 1 - i).cloned().unwrap_or_default(),
            _ => String::new(),
        })
        .label_style((FONT, 13))
        .axis_desc_style((FONT, LABEL))
        .draw()?;
    let cells = (0..n).flat_map(|s| (0..m).map(move |k| (s, k)));
    c.draw_series(cells.map(|(s, k)| {
        let v = t.outputs[s][k].clamp(0.0, 1.0);
        let v = match o.binary {
            Some(th) => f32::from(u8::from(v > th)),
            None => v,
        };
        let g = (255.0 * (1.0 - v)).round() as u8;
        let y = m - 1 - k;
        Rectangle::new(
            [(s as f64, SegmentValue::Exact(y)), (s as f64 + 1.0, SegmentValue::Exact(y + 1))],
            RGBColor(g, g, g).filled(),
        )
    }))?;
    if let Some(lib) = lib {
        let ranks: std::collections::HashMap<_, _> = lib.patterns().into_iter().enumerate().map(|(i, p)| (p, i + 1)).collect();
        let ids: Vec<Option<usize>> = t.outputs[..n]
            .iter()
            .map(|a| binarize(a, lib.threshold()).ok().and_then(|p| ranks.get(&p).copied()))
            .collect();
        let top = ids.iter().flatten().max().copied().unwrap_or(1) as f64;
        let mut s = ChartBuilder::on(&strip)
            .margin(12)
            .margin_top(0)
            .x_label_area_size(45)
            .y_label_area_size(110)
            .build_cartesian_2d(0f64..n as f64, 0f64..1f64)?;
        s.configure_mesh()
            .disable_mesh()
            .x_desc("decision step (colour: pattern rank in the library, white: not in it)")
            .y_labels(0)
            .label_style((FONT, 13))
            .axis_desc_style((FONT, LABEL))
            .draw()?;
        s.draw_series(ids.iter().enumerate().map(|(i, id)| {
            let col = match id {
                Some(r) => ViridisRGB::get_color((*r as f64 - 1.0) / top.max(1.0)).filled(),
                None => WHITE.filled(),
            };
            Rectangle::new([(i as f64, 0.0), (i as f64 + 1.0, 1.0)], col)
        }))?;
    }
    Ok(())
}
