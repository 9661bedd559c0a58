//! Gait filmstrip: stick-figure frames of an episode (bodies, muscles coloured by activation,
//! obstacles, floor) as a PNG strip, and the whole episode as an animated GIF.

use super::episode::Trace;
use super::{CAPTION, FONT, LABEL};
use crate::env::runner::Skeleton;
use anyhow::{Result, bail};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::Path;

fn muscle_colour(a: f64) -> RGBColor {
    // Light grey (inactive) to red (fully active).
    let a = a.clamp(0.0, 1.0);
    RGBColor((200.0 + 55.0 * a) as u8, (200.0 * (1.0 - a)) as u8, (200.0 * (1.0 - a)) as u8)
}

fn draw_pose<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, sk: &Skeleton, title: &str) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let cx = sk.pelvis[0];
    let mut c = ChartBuilder::on(area)
        .caption(title, (FONT, LABEL))
        .margin(4)
        .build_cartesian_2d((cx - 0.9)..(cx + 0.9), -0.1f64..1.8)?;
    // Floor and obstacles.
    c.draw_series(std::iter::once(Rectangle::new(
        [(cx - 0.9, -0.1), (cx + 0.9, 0.0)],
        RGBColor(150, 120, 90).filled(),
    )))?;
    for o in &sk.obstacles {
        if (o[0] - cx).abs() < 1.2 {
            let pts: Vec<(f64, f64)> = (0..=32)
                .map(|k| {
                    let t = k as f64 / 32.0 * std::f64::consts::TAU;
                    (o[0] + o[2] * t.cos(), o[1] + o[2] * t.sin())
                })
                .collect();
            c.draw_series(std::iter::once(Polygon::new(pts, RGBColor(110, 110, 110).filled())))?;
        }
    }
    // Muscles under the bones.
    for (i, path) in sk.muscles.iter().enumerate() {
        let col = muscle_colour(sk.activations[i]);
        c.draw_series(std::iter::once(PathElement::new(
            path.iter().map(|p| (p[0], p[1])).collect::<Vec<_>>(),
            col.stroke_width(3),
        )))?;
    }
    let bone = |a: [f64; 2], b: [f64; 2]| PathElement::new(vec![(a[0], a[1]), (b[0], b[1])], BLACK.stroke_width(4));
    c.draw_series([bone(sk.pelvis, sk.torso), bone(sk.torso, sk.head)])?;
    c.draw_series(std::iter::once(Circle::new((sk.head[0], sk.head[1]), 10, BLACK.stroke_width(3))))?;
    for (s, leg) in sk.legs.iter().enumerate() {
        // The left leg (s = 1) a little lighter, as seen from the right.
        let col = if s == 0 { BLACK } else { RGBColor(90, 90, 90) };
        let b = |a: [f64; 2], b: [f64; 2]| PathElement::new(vec![(a[0], a[1]), (b[0], b[1])], col.stroke_width(4));
        c.draw_series([
            b(sk.pelvis, leg[0]),
            b(leg[0], leg[1]),
            b(leg[1], leg[2]),
            b(leg[2], leg[3]),
            b(leg[3], leg[4]),
            b(leg[2], leg[4]),
        ])?;
    }
    Ok(())
}

fn draw_strip<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, t: &Trace, picks: &[usize]) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let (head, body) = root.split_vertically(40);
    head.titled(
        &format!(
            "Gait: {} control steps{}",
            t.frames.len() - 1,
            t.distance.map(|d| format!(", {d:.2} m")).unwrap_or_default()
        ),
        (FONT, CAPTION),
    )?;
    let panels = body.split_evenly((1, picks.len()));
    for (p, &i) in panels.iter().zip(picks) {
        draw_pose(p, &t.frames[i], &format!("t = {:.2} s", i as f64 * 0.01))?;
    }
    Ok(())
}

/// A PNG/SVG strip of `n` evenly spaced frames.
pub fn strip(t: &Trace, n: usize, out: &Path) -> Result<()> {
    if t.frames.is_empty() {
        bail!("gait: the episode was traced without poses (runner only)");
    }
    let n = n.clamp(1, t.frames.len());
    let picks: Vec<usize> = (0..n).map(|k| k * (t.frames.len() - 1) / (n - 1).max(1)).collect();
    crate::render_to!(out, ((220 * n) as u32, 460), draw_strip, t, &picks)
}

/// An animated GIF of the episode, every `every`-th control step (at 100/`every` fps real time).
pub fn gif(t: &Trace, every: usize, out: &Path) -> Result<()> {
    if t.frames.is_empty() {
        bail!("gait: the episode was traced without poses (runner only)");
    }
    if !out.extension().is_some_and(|e| e.eq_ignore_ascii_case("gif")) {
        bail!("{}: the animation is written as .gif", out.display());
    }
    super::init_font();
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)?;
    }
    let tmp = super::temp_path(out);
    let every = every.max(1);
    {
        let root = BitMapBackend::gif(&tmp, (360, 420), (10 * every) as u32)?.into_drawing_area();
        for (i, f) in t.frames.iter().enumerate().step_by(every) {
            root.fill(&WHITE)?;
            draw_pose(&root, f, &format!("t = {:.2} s", i as f64 * 0.01))?;
            root.present()?;
        }
    }
    std::fs::rename(&tmp, out)?;
    Ok(())
}

/// One frame of the stick figure as packed RGB bytes (`height` rows of `width` pixels), the
/// Python env's `render_mode="rgb_array"`.
pub fn frame_rgb(sk: &Skeleton, title: &str, width: u32, height: u32) -> Result<Vec<u8>> {
    if width < 32 || height < 32 {
        bail!("gait frame: {width}x{height} pixels is too small (32x32 at least)");
    }
    super::init_font();
    let mut buf = vec![255u8; (width * height * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (width, height)).into_drawing_area();
        draw_pose(&root, sk, title)?;
        root.present()?;
    }
    Ok(buf)
}
