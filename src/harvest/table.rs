//! Text renderings of a library: the paper-style table (Markdown, CSV, JSON) and a stats
//! summary.

use super::library::{LibraryStats, Ranked};
use anyhow::Result;

/// Table output format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// A Markdown table like the paper's.
    Markdown,
    /// `id,pattern,count,percent,cumulative_percent`.
    Csv,
    /// A JSON array of rows.
    Json,
}

/// Render ranked rows. A partial library's Markdown table says so under the table.
pub fn render(rows: &[Ranked], format: Format, partial: bool) -> Result<String> {
    Ok(match format {
        Format::Markdown => {
            let mut s = String::from("| ID | Muscles-activation pattern | Occur. freq. (%) | Sum (%) |\n|---:|:---|---:|---:|\n");
            for r in rows {
                s += &format!("| {} | `{}` | {:.1} | {:.1} |\n", r.id, r.pattern, r.percent, r.cumulative_percent);
            }
            if partial {
                s += "\n(partial library: the rows do not cover every counted step)\n";
            }
            s
        }
        Format::Csv => {
            let mut s = String::from("id,pattern,count,percent,cumulative_percent\n");
            for r in rows {
                s += &format!("{},{},{},{:.4},{:.4}\n", r.id, r.pattern, r.count, r.percent, r.cumulative_percent);
            }
            s
        }
        Format::Json => serde_json::to_string_pretty(rows)? + "\n",
    })
}

/// A human-readable statistics summary.
pub fn stats_text(st: &LibraryStats) -> String {
    let mut s = format!(
        "steps {}\nunique patterns {}\nfolded (mirror) unique {}\nper-leg unique {}\nsingletons {}\ntop-8 share {:.1}%\n",
        st.total_steps,
        st.unique,
        st.folded_unique,
        st.legs_unique,
        st.singletons,
        100.0 * st.top8_share
    );
    match (st.pareto_exponent, st.pareto_r_squared) {
        (Some(e), Some(r2)) => s += &format!("rank-frequency exponent {e:.3} (log-log least squares, R^2 {r2:.3})\n"),
        _ => s += "rank-frequency exponent: needs 3 or more patterns\n",
    }
    if let Some(f) = st.saturation {
        s += &format!("saturation {:.1}% of outputs within 0.05 of 0 or 1\n", 100.0 * f);
    }
    if st.partial {
        s += "partial library (the rows do not cover every counted step)\n";
    }
    s
}
