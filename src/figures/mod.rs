//! Figures for reports, one module per figure, drawn with plotters to PNG or SVG (by the
//! output's extension) with a bundled font (DejaVu Sans, `assets/fonts`), so a fresh machine
//! needs no fontconfig or freetype.
//!
//! * [`pareto`]: pattern frequencies (bars + cumulative share) and the log-log rank-frequency
//!   fit; raw, folded or per-leg.
//! * [`qrange`]: max/min of `Q(s, p)` over a library and `Q(s, actor(s))` along an episode.
//! * [`raster`]: muscle-activation raster (18 rows x steps, grey scale; optional binarized view).
//! * [`curves`]: return and distance vs env steps, mean and min-max band across seeds.
//! * [`table`]: the paper-style pattern table as Markdown and CSV.
//! * [`rarefaction`]: expected unique patterns against sample size, the paper's point marked.
//! * [`gait`]: stick-figure filmstrip (PNG) and animated GIF of an episode.

pub mod curves;
pub mod episode;
pub mod gait;
pub mod pareto;
pub mod qrange;
pub mod rarefaction;
pub mod raster;
pub mod table;

use anyhow::{Result, bail};
use std::path::{Path, PathBuf};
use std::sync::Once;

/// The font family every figure uses (registered from the bundled file).
pub const FONT: &str = "sans-serif";
static FONT_BYTES: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
static REGISTER: Once = Once::new();

/// Register the bundled font with plotters (idempotent).
pub fn init_font() {
    REGISTER.call_once(|| {
        for style in [plotters::style::FontStyle::Normal, plotters::style::FontStyle::Bold] {
            plotters::style::register_font(FONT, style, FONT_BYTES).unwrap_or_else(|_| panic!("bundled font is a valid TTF"));
        }
    });
}

/// Output kinds, by file extension.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// `.png`
    Png,
    /// `.svg`
    Svg,
}

impl Format {
    /// The format of an output path; anything but .png/.svg is an error naming it.
    pub fn of(path: &Path) -> Result<Self> {
        match path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref() {
            Some("png") => Ok(Self::Png),
            Some("svg") => Ok(Self::Svg),
            _ => bail!("{}: figures are written as .png or .svg", path.display()),
        }
    }
}

/// A sibling temp path with the same extension (the backends pick the encoder by it), for
/// atomic writes: draw there, then rename.
pub fn temp_path(path: &Path) -> PathBuf {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("out");
    let stem = path.file_stem().and_then(|e| e.to_str()).unwrap_or("figure");
    path.with_file_name(format!(".{stem}.tmp{}.{ext}", std::process::id()))
}

/// Draw with `$render(&root, args...)` onto a PNG or SVG at `$path` of `$size`, atomically.
#[macro_export]
macro_rules! render_to {
    ($path:expr, $size:expr, $render:path $(, $arg:expr)* $(,)?) => {{
        use plotters::prelude::*;
        $crate::figures::init_font();
        let path: &std::path::Path = $path;
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)?;
        }
        let tmp = $crate::figures::temp_path(path);
        let drawn: anyhow::Result<()> = (|| {
            match $crate::figures::Format::of(path)? {
                $crate::figures::Format::Png => {
                    let root = BitMapBackend::new(&tmp, $size).into_drawing_area();
                    root.fill(&WHITE)?;
                    $render(&root $(, $arg)*)?;
                    root.present()?;
                }
                $crate::figures::Format::Svg => {
                    let root = SVGBackend::new(&tmp, $size).into_drawing_area();
                    root.fill(&WHITE)?;
                    $render(&root $(, $arg)*)?;
                    root.present()?;
                }
            }
            Ok(())
        })();
        match drawn {
            Ok(()) => std::fs::rename(&tmp, path).map_err(anyhow::Error::from),
            Err(e) => {
                let _ = std::fs::remove_file(&tmp);
                Err(e.context(format!("drawing {}", path.display())))
            }
        }
    }};
}

/// The house palette: one colour per series, colour-blind safe (Okabe-Ito).
pub const PALETTE: [plotters::style::RGBColor; 7] = [
    plotters::style::RGBColor(0, 114, 178),
    plotters::style::RGBColor(213, 94, 0),
    plotters::style::RGBColor(0, 158, 115),
    plotters::style::RGBColor(204, 121, 167),
    plotters::style::RGBColor(230, 159, 0),
    plotters::style::RGBColor(86, 180, 233),
    plotters::style::RGBColor(0, 0, 0),
];

/// Caption font size.
pub const CAPTION: u32 = 22;
/// Axis label font size.
pub const LABEL: u32 = 16;
