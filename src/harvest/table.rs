//! Text renderings of a library: the paper-style table (Markdown, CSV, JSON) and a stats
//! summary.

use super::library::{AtSteps, LibraryStats, PerEpisode, Ranked, StepUnit};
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

/// The `patterns stats` report: [`stats_text`], the per-episode statistics and, with `at`, a
/// sample's (each line ends in a newline).
pub fn stats_report(st: &LibraryStats, per: Option<&PerEpisode>, at: Option<&AtSteps>) -> String {
    let mut s = format!("{}\n", stats_text(st));
    s += &match per {
        Some(p) => format!(
            "per episode ({} episodes, {:.0} steps each): unique {:.1} ± {:.1}, folded {:.1} ± {:.1}, per-leg {:.1} ± {:.1}, singletons {:.1} ± {:.1}, top-8 share {:.1} ± {:.1}%, exponent {:.2} ± {:.2}\n",
            p.episodes,
            p.steps.mean,
            p.unique.mean,
            p.unique.std,
            p.folded_unique.mean,
            p.folded_unique.std,
            p.legs_unique.mean,
            p.legs_unique.std,
            p.singletons.mean,
            p.singletons.std,
            100.0 * p.top8_share.mean,
            100.0 * p.top8_share.std,
            p.pareto_exponent.mean,
            p.pareto_exponent.std
        ),
        None => "per episode: no per-episode counts in this library (harvested before them)\n".into(),
    };
    if let Some(a) = at {
        let unit = match a.unit {
            StepUnit::ControlStep => "control steps",
            StepUnit::Decision => "decisions",
        };
        s += &format!(
            "in a sample of {} {unit} ({} decisions): {:.1} unique patterns expected, top-8 share {:.1}%\n",
            a.at_steps,
            a.decisions,
            a.unique_at_steps,
            100.0 * a.top8_share_at_steps
        );
        if a.unique_at_steps_by_source.len() > 1 {
            for (id, u) in &a.unique_at_steps_by_source {
                s += &format!("  from {id} alone: {u:.1} unique patterns expected\n");
            }
        }
    }
    s
}

/// The `patterns stats --json` object: the statistics, `per_episode`, and the sample's fields.
pub fn stats_json(st: &LibraryStats, per: Option<&PerEpisode>, at: Option<&AtSteps>) -> Result<serde_json::Value> {
    let mut v = serde_json::to_value(st)?;
    v["per_episode"] = serde_json::to_value(per)?;
    if let Some(a) = at {
        for (k, x) in serde_json::to_value(a)?.as_object().into_iter().flatten() {
            v[k] = x.clone();
        }
    }
    Ok(v)
}
