//! `musclepat patterns`: show, merge and summarise pattern libraries.

use super::*;

#[derive(Clone, Copy, clap::ValueEnum)]
pub(super) enum TableFormat {
    Md,
    Csv,
    Json,
}

#[derive(Subcommand)]
pub(super) enum PatternsCmd {
    /// The paper-style table: ID, pattern, occurrence %, cumulative %.
    Show {
        /// Library file (or `--library FILE`).
        #[arg(required_unless_present = "library_flag", conflicts_with = "library_flag")]
        library: Option<PathBuf>,
        /// Library file.
        #[arg(long = "library", id = "library_flag", value_name = "FILE")]
        library_flag: Option<PathBuf>,
        #[command(flatten)]
        view: ViewArgs,
        /// Only the K most frequent rows.
        #[arg(long)]
        top: Option<usize>,
        /// Output format.
        #[arg(long, value_enum, default_value = "md")]
        format: TableFormat,
    },
    /// Merge libraries (counts add; commutative and associative).
    Merge {
        /// Libraries to merge (or each as `--library FILE`).
        libraries: Vec<PathBuf>,
        /// A library to merge (repeatable), as the positional files.
        #[arg(long = "library", value_name = "FILE")]
        library_flags: Vec<PathBuf>,
        /// Output library.
        #[arg(long)]
        out: PathBuf,
    },
    /// Statistics: unique patterns, folded and per-leg uniques, singletons, top-8 share,
    /// rank-frequency exponent, saturation.
    Stats {
        /// Library file (or `--library FILE`).
        #[arg(required_unless_present = "library_flag", conflicts_with = "library_flag")]
        library: Option<PathBuf>,
        /// Library file.
        #[arg(long = "library", id = "library_flag", value_name = "FILE")]
        library_flag: Option<PathBuf>,
        /// Also the statistics of a sample of this many steps drawn from the library
        /// (rarefaction; the paper's sample is one 1000-step episode).
        #[arg(long)]
        at_steps: Option<u64>,
        /// Unit of `--at-steps`: decisions (the default, as `harvest --per`'s) or control steps
        /// (each decision as often as it was held: the paper's 1000-step episode).
        #[arg(long, value_enum, default_value = "decision")]
        per: harvest::StepUnit,
        /// One JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Two libraries side by side: shared patterns, the share of each one's steps the other's
    /// patterns cover, top-8 overlap, the mean Hamming distance to the other's nearest pattern.
    Compare {
        /// Library A.
        a: PathBuf,
        /// Library B.
        b: PathBuf,
        #[command(flatten)]
        view: ViewArgs,
        /// One JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Write the paper's printed top-8 table as a (partial) library.
    Paper {
        /// Output library.
        #[arg(long, default_value = "patterns/paper-top8.json")]
        out: PathBuf,
    },
}

pub(super) fn cmd_patterns(c: PatternsCmd) -> Result<()> {
    match c {
        PatternsCmd::Show {
            library,
            library_flag,
            view,
            top,
            format,
        } => {
            let library = one_path(library, library_flag, "--library FILE")?;
            let lib = PatternLibrary::load(&library)?;
            if lib.is_empty() {
                bail!("{}: the library is empty", library.display());
            }
            let rows: Vec<_> = lib.ranked(view.view()).into_iter().take(top.unwrap_or(usize::MAX)).collect();
            print!("{}", harvest::table::render(&rows, format.into(), lib.is_partial())?);
        }
        PatternsCmd::Merge {
            libraries,
            library_flags,
            out,
        } => {
            let libraries: Vec<PathBuf> = libraries.into_iter().chain(library_flags).collect();
            if libraries.len() < 2 {
                bail!("patterns merge: give two or more libraries, got {}", libraries.len());
            }
            let lib = harvest::merge_files(&libraries)?;
            lib.save(&out)?;
            println!(
                "wrote {}: {} libraries, {} steps, {} unique patterns",
                out.display(),
                libraries.len(),
                lib.total_steps(),
                lib.len()
            );
        }
        PatternsCmd::Stats {
            library,
            library_flag,
            at_steps,
            per,
            json,
        } => {
            let library = one_path(library, library_flag, "--library FILE")?;
            let lib = PatternLibrary::load(&library)?;
            let st = lib.stats();
            let at = at_steps
                .map(|n| lib.at_steps(n, per))
                .transpose()
                .with_context(|| format!("{}: --at-steps", library.display()))?;
            let per = lib.per_episode_stats();
            if json {
                println!("{}", harvest::table::stats_json(&st, per.as_ref(), at.as_ref())?);
            } else {
                print!("{}", harvest::table::stats_report(&st, per.as_ref(), at.as_ref()));
            }
        }
        PatternsCmd::Compare { a, b, view, json } => {
            let (la, lb) = (PatternLibrary::load(&a)?, PatternLibrary::load(&b)?);
            let c = la
                .compare(&lb, view.view())
                .with_context(|| format!("{} against {}", a.display(), b.display()))?;
            if json {
                let mut v = serde_json::to_value(&c)?;
                v["a"] = a.display().to_string().into();
                v["b"] = b.display().to_string().into();
                println!("{v}");
            } else {
                let dist = |d: Option<f64>| d.map_or("-".to_string(), |d| format!("{d:.2}"));
                println!("A = {}\nB = {}\nview: {:?}", a.display(), b.display(), c.view);
                println!("| | A | B |\n|---|---:|---:|");
                println!("| steps | {} | {} |", c.stats_a.total_steps, c.stats_b.total_steps);
                println!("| unique patterns | {} | {} |", c.unique_a, c.unique_b);
                println!("| top-8 share | {:.1}% | {:.1}% |", 100.0 * c.top8_share_a, 100.0 * c.top8_share_b);
                println!("| per-leg patterns | {} | {} |", c.stats_a.legs_unique, c.stats_b.legs_unique);
                let sat = |s: Option<f64>| s.map_or("-".to_string(), |s| format!("{:.1}%", 100.0 * s));
                println!("| saturation | {} | {} |", sat(c.stats_a.saturation), sat(c.stats_b.saturation));
                println!(
                    "| steps on patterns the other holds | {:.1}% | {:.1}% |",
                    100.0 * c.a_steps_in_b,
                    100.0 * c.b_steps_in_a
                );
                println!(
                    "| mean Hamming distance to the other's nearest pattern | {} | {} |",
                    dist(c.a_to_b_hamming),
                    dist(c.b_to_a_hamming)
                );
                println!(
                    "shared: {} patterns (Jaccard {:.3}); {} of each one's top 8 in the other's",
                    c.shared, c.jaccard, c.top8_shared
                );
            }
        }
        PatternsCmd::Paper { out } => {
            let lib = harvest::paper_top8()?;
            lib.save(&out)?;
            println!("wrote {} (partial: the paper's top 8 of 214 patterns)", out.display());
        }
    }
    Ok(())
}

impl From<TableFormat> for harvest::table::Format {
    fn from(f: TableFormat) -> Self {
        match f {
            TableFormat::Md => Self::Markdown,
            TableFormat::Csv => Self::Csv,
            TableFormat::Json => Self::Json,
        }
    }
}
