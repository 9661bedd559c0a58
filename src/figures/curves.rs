//! Learning curves: episodic return and distance vs env steps from `train.csv` files, one
//! line per run (the mean across its seeds) with the min-max band across seeds, and the
//! greedy validations' mean distance from `validation.csv` where every run has one. DDPG,
//! exploration and DQN runs share the columns `step`, `return`, `distance`.

use super::{CAPTION, FONT, LABEL, PALETTE};
use crate::run::agent_dirs;
use anyhow::{Context, Result, bail};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// One run's curves on a common step grid.
#[derive(Debug, Clone)]
pub struct RunCurves {
    /// Label (the run folder).
    pub label: String,
    /// Grid of env steps.
    pub steps: Vec<f64>,
    /// Per grid point: (mean, min, max) across seeds of the smoothed return.
    pub ret: Vec<(f64, f64, f64)>,
    /// The same for distance, when the env reports it.
    pub distance: Option<Vec<(f64, f64, f64)>>,
    /// The same for the validations' mean distance (`validation.csv`, the latest validation
    /// at or before each grid point, not smoothed), when every seed has validated.
    pub validation: Option<Vec<(f64, f64, f64)>>,
    /// Seeds (agents) in the run.
    pub seeds: usize,
}

struct Log {
    step: Vec<f64>,
    ret: Vec<f64>,
    dist: Vec<Option<f64>>,
}

/// The records of CSV log `path` (`what` names it in errors) and the positions of the
/// columns `names`, each of which must exist.
fn read_rows<const N: usize>(path: &Path, what: &str, names: [&str; N]) -> Result<([usize; N], Vec<csv::StringRecord>)> {
    let mut rd = csv::Reader::from_path(path).with_context(|| format!("{}: cannot read the {what}", path.display()))?;
    let h = rd.headers()?.clone();
    let mut cols = [0; N];
    for (c, name) in cols.iter_mut().zip(names) {
        *c = h
            .iter()
            .position(|x| x == name)
            .with_context(|| format!("{}: no `{name}` column", path.display()))?;
    }
    let rows = rd
        .records()
        .enumerate()
        .map(|(i, r)| r.with_context(|| format!("{}: row {}", path.display(), i + 2)))
        .collect::<Result<_>>()?;
    Ok((cols, rows))
}

/// Field `c` of record `i` (the first after the header is 0) of log `path`, as a number.
fn number(path: &Path, i: usize, rec: &csv::StringRecord, c: usize) -> Result<f64> {
    rec.get(c)
        .unwrap_or("")
        .parse::<f64>()
        .with_context(|| format!("{}: row {}: not a number", path.display(), i + 2))
}

fn read_log(path: &Path) -> Result<Log> {
    let ([cs, cr, cd], rows) = read_rows(path, "training log", ["step", "return", "distance"])?;
    let mut log = Log {
        step: vec![],
        ret: vec![],
        dist: vec![],
    };
    for (i, rec) in rows.iter().enumerate() {
        log.step.push(number(path, i, rec, cs)?);
        log.ret.push(number(path, i, rec, cr)?);
        log.dist.push(rec.get(cd).filter(|s| !s.is_empty()).and_then(|s| s.parse().ok()));
    }
    if log.step.is_empty() {
        bail!("{}: the training log has no episodes yet", path.display());
    }
    Ok(log)
}

/// The steps and mean distances of an agent folder's validations (None: no `validation.csv`,
/// no row in it, or an env without distance, whose rows leave it empty).
fn read_validation(dir: &Path) -> Result<Option<(Vec<f64>, Vec<f64>)>> {
    let path = dir.join("validation.csv");
    if !path.exists() {
        return Ok(None);
    }
    let ([cs, cd], rows) = read_rows(&path, "validation log", ["step", "mean_distance"])?;
    let (mut steps, mut dist) = (Vec::new(), Vec::new());
    for (i, rec) in rows.iter().enumerate() {
        if rec.get(cd).unwrap_or("").is_empty() {
            return Ok(None);
        }
        steps.push(number(&path, i, rec, cs)?);
        dist.push(number(&path, i, rec, cd)?);
    }
    Ok((!steps.is_empty()).then_some((steps, dist)))
}

/// Smooth with a trailing window of `w` episodes, then sample at `grid` (last value at or
/// before each point; NaN before the first episode).
fn sample(step: &[f64], v: &[f64], w: usize, grid: &[f64]) -> Vec<f64> {
    let smooth: Vec<f64> = (0..v.len())
        .map(|i| {
            let lo = (i + 1).saturating_sub(w);
            v[lo..=i].iter().sum::<f64>() / (i + 1 - lo) as f64
        })
        .collect();
    grid.iter()
        .map(|g| match step.iter().rposition(|s| s <= g) {
            Some(i) => smooth[i],
            None => f64::NAN,
        })
        .collect()
}

fn band(per_seed: &[Vec<f64>], k: usize) -> (f64, f64, f64) {
    let vals: Vec<f64> = per_seed.iter().map(|s| s[k]).filter(|v| v.is_finite()).collect();
    if vals.is_empty() {
        return (f64::NAN, f64::NAN, f64::NAN);
    }
    let mean = vals.iter().sum::<f64>() / vals.len() as f64;
    (
        mean,
        vals.iter().copied().fold(f64::INFINITY, f64::min),
        vals.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    )
}

/// Read the logs of a run (an agent folder or a folder of them).
pub fn load(run: &Path, window: usize) -> Result<RunCurves> {
    let dirs: Vec<PathBuf> = agent_dirs(run)?;
    let logs: Vec<Log> = dirs.iter().map(|d| read_log(&d.join("train.csv"))).collect::<Result<_>>()?;
    let last = logs.iter().map(|l| *l.step.last().expect("non-empty")).fold(0.0, f64::max);
    let grid: Vec<f64> = (1..=200).map(|i| last * i as f64 / 200.0).collect();
    let rets: Vec<Vec<f64>> = logs.iter().map(|l| sample(&l.step, &l.ret, window, &grid)).collect();
    let has_dist = logs.iter().all(|l| l.dist.iter().all(Option::is_some));
    let distance = has_dist.then(|| {
        let ds: Vec<Vec<f64>> = logs
            .iter()
            .map(|l| {
                sample(
                    &l.step,
                    &l.dist.iter().map(|d| d.unwrap_or(f64::NAN)).collect::<Vec<_>>(),
                    window,
                    &grid,
                )
            })
            .collect();
        (0..grid.len()).map(|k| band(&ds, k)).collect()
    });
    let vals: Vec<Option<(Vec<f64>, Vec<f64>)>> = dirs.iter().map(|d| read_validation(d)).collect::<Result<_>>()?;
    let validation = vals.iter().all(Option::is_some).then(|| {
        let vs: Vec<Vec<f64>> = vals.iter().flatten().map(|(st, d)| sample(st, d, 1, &grid)).collect();
        (0..grid.len()).map(|k| band(&vs, k)).collect()
    });
    Ok(RunCurves {
        label: run.display().to_string(),
        ret: (0..grid.len()).map(|k| band(&rets, k)).collect(),
        steps: grid,
        distance,
        validation,
        seeds: dirs.len(),
    })
}

/// Draw the curves of several runs side by side (return; distance when every run has it; the
/// validations' distance when every run has them), each named in the legend by its path as
/// given.
pub fn plot(runs: &[PathBuf], out: &Path) -> Result<()> {
    let named: Vec<(PathBuf, String)> = runs.iter().map(|r| (r.clone(), r.display().to_string())).collect();
    plot_named(&named, out)
}

/// [`plot`] with each run's legend name given (the pipeline names its stages' folders).
pub fn plot_named(runs: &[(PathBuf, String)], out: &Path) -> Result<()> {
    if runs.is_empty() {
        bail!("curves: no runs given");
    }
    let curves: Vec<RunCurves> = runs
        .iter()
        .map(|(r, name)| load(r, 10).map(|c| RunCurves { label: name.clone(), ..c }))
        .collect::<Result<_>>()?;
    let mut panels = vec![Panel::Return];
    if curves.iter().all(|c| c.distance.is_some()) {
        panels.push(Panel::Distance);
        if curves.iter().all(|c| c.validation.is_some()) {
            panels.push(Panel::Validation);
        }
    }
    let size = if panels.len() == 1 {
        (800, 520)
    } else {
        (700 * panels.len() as u32, 520)
    };
    crate::render_to!(out, size, draw, &curves, &panels)
}

/// What one panel of the figure shows.
#[derive(Clone, Copy, PartialEq)]
enum Panel {
    Return,
    Distance,
    Validation,
}

fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, curves: &[RunCurves], panels: &[Panel]) -> Result<()>
where
    DB::ErrorType: 'static,
{
    let areas: Vec<DrawingArea<DB, Shift>> = root.split_evenly((1, panels.len()));
    for (&panel, area) in panels.iter().zip(&areas) {
        let get = |c: &RunCurves| -> Vec<(f64, f64, f64)> {
            match panel {
                Panel::Return => c.ret.clone(),
                Panel::Distance => c.distance.clone().unwrap_or_default(),
                Panel::Validation => c.validation.clone().unwrap_or_default(),
            }
        };
        let xmax = curves.iter().map(|c| *c.steps.last().unwrap_or(&1.0)).fold(1.0, f64::max);
        let (lo, hi) = curves
            .iter()
            .flat_map(get)
            .filter(|v| v.0.is_finite())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v.1), b.max(v.2)));
        if !lo.is_finite() {
            bail!("curves: no finite values to draw");
        }
        let pad = ((hi - lo) * 0.05).max(1e-6);
        let (title, ylab) = match panel {
            Panel::Return => ("Episodic return (mean of 10 episodes)", "return"),
            Panel::Distance => ("Distance per episode (mean of 10 episodes)", "distance (m)"),
            Panel::Validation => ("Greedy validation: mean distance", "distance (m)"),
        };
        let mut c = ChartBuilder::on(area)
            .caption(title, (FONT, CAPTION))
            .margin(12)
            .x_label_area_size(45)
            .y_label_area_size(70)
            .build_cartesian_2d(0f64..xmax, (lo - pad)..(hi + pad))?;
        c.configure_mesh()
            .x_desc("env steps (agent decisions)")
            .y_desc(ylab)
            .x_label_formatter(&|x| {
                if *x >= 1e6 {
                    format!("{:.1}M", x / 1e6)
                } else if *x >= 1e3 {
                    format!("{:.0}k", x / 1e3)
                } else {
                    format!("{x:.0}")
                }
            })
            .label_style((FONT, LABEL))
            .axis_desc_style((FONT, LABEL))
            .draw()?;
        for (i, cv) in curves.iter().enumerate() {
            let col = PALETTE[i % PALETTE.len()];
            let pts: Vec<(f64, (f64, f64, f64))> = cv.steps.iter().copied().zip(get(cv)).filter(|(_, v)| v.0.is_finite()).collect();
            if cv.seeds > 1 {
                let mut poly: Vec<(f64, f64)> = pts.iter().map(|(x, v)| (*x, v.2)).collect();
                poly.extend(pts.iter().rev().map(|(x, v)| (*x, v.1)));
                c.draw_series(std::iter::once(Polygon::new(poly, col.mix(0.18).filled())))?;
            }
            c.draw_series(LineSeries::new(pts.iter().map(|(x, v)| (*x, v.0)), col.stroke_width(2)))?
                .label(format!("{} ({} seed{})", cv.label, cv.seeds, if cv.seeds == 1 { "" } else { "s" }))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], col.stroke_width(2)));
        }
        c.configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .label_font((FONT, 14))
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()?;
    }
    Ok(())
}
