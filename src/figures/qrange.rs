//! Q-value range along an episode: for every decision the max and min of `Q(s, p)` over the
//! library's patterns and `Q(s, actor(s))` (the paper's figure "Q-value range").

use super::episode::Trace;
use super::{CAPTION, FONT, LABEL, PALETTE};
use anyhow::{Result, bail};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

/// Draw the Q-value range of a traced episode (traced with a library) to `out`.
pub fn plot(trace: &Trace, out: &Path) -> Result<()> {
    if trace.q_actor.is_empty() {
        bail!(
            "qrange: {}: a {} agent has no critic Q(s, a) to draw (a DDPG or DQN agent has one)",
            trace.agent,
            trace.variant
        );
    }
    if trace.q_max.is_empty() {
        bail!("qrange: the episode was traced without a library (no Q range)");
    }
    crate::render_to!(out, (1200, 520), draw, trace)
}

fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, t: &Trace) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let n = t.q_max.len();
    let all = t.q_max.iter().chain(&t.q_min).chain(&t.q_actor).copied();
    let (lo, hi) = all.fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    let pad = ((hi - lo) * 0.08).max(1e-3);
    let dt = 0.01 * t.action_repeat as f64;
    let mut c = ChartBuilder::on(root)
        .caption("Q-value range over the pattern library along an episode", (FONT, CAPTION))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(0f64..(n as f64 * dt).max(dt), f64::from(lo - pad)..f64::from(hi + pad))?;
    c.configure_mesh()
        .x_desc("time (s)")
        .y_desc("Q (discounted return)")
        .label_style((FONT, LABEL))
        .axis_desc_style((FONT, LABEL))
        .draw()?;
    let x = |i: usize| i as f64 * dt;
    c.draw_series(AreaSeries::new(
        (0..n).map(|i| (x(i), f64::from(t.q_max[i]))),
        f64::from(lo - pad),
        PALETTE[5].mix(0.15),
    ))?;
    for (v, name, col) in [
        (&t.q_max, "max over library", PALETTE[0]),
        (&t.q_min, "min over library", PALETTE[2]),
        (&t.q_actor, "actor's proposal", PALETTE[1]),
    ] {
        c.draw_series(LineSeries::new((0..n).map(|i| (x(i), f64::from(v[i]))), col.stroke_width(2)))?
            .label(name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], col.stroke_width(2)));
    }
    c.configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .label_font((FONT, LABEL))
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()?;
    Ok(())
}
