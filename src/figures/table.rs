//! The paper-style pattern table (ID, pattern, occurrence %, cumulative %), written as a
//! Markdown file and a CSV file side by side.

use crate::harvest::table::{Format, render};
use crate::harvest::{PatternLibrary, View};
use crate::util::write_atomic;
use anyhow::{Result, bail};
use std::path::{Path, PathBuf};

/// Write `out` (.md) and its .csv sibling; returns both paths.
pub fn write(lib: &PatternLibrary, view: View, top: Option<usize>, out: &Path) -> Result<(PathBuf, PathBuf)> {
    if lib.is_empty() {
        bail!("table: the pattern library is empty");
    }
    let rows: Vec<_> = lib.ranked(view).into_iter().take(top.unwrap_or(usize::MAX)).collect();
    let md = out.with_extension("md");
    let csv = out.with_extension("csv");
    write_atomic(&md, render(&rows, Format::Markdown, lib.is_partial())?.as_bytes())?;
    write_atomic(&csv, render(&rows, Format::Csv, lib.is_partial())?.as_bytes())?;
    Ok((md, csv))
}
