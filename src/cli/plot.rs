//! `musclepat plot`: the figures.

use super::*;

#[derive(Args)]
pub(super) struct EpisodeArgs {
    /// Agent folder (or a run folder: its first agent).
    #[arg(long)]
    run: PathBuf,
    /// Episode seed (offset from the evaluation seeds).
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

#[derive(Subcommand)]
pub(super) enum PlotCmd {
    /// Pattern frequencies with cumulative share, and the log-log rank-frequency fit.
    Pareto {
        /// Library file.
        #[arg(long)]
        library: PathBuf,
        #[command(flatten)]
        view: ViewArgs,
        /// Output file.
        #[arg(long, default_value = "plots/pareto.png")]
        out: PathBuf,
    },
    /// Max/min Q over the library and Q of the actor's proposal along an episode.
    Qrange {
        #[command(flatten)]
        episode: EpisodeArgs,
        /// Library file.
        #[arg(long)]
        library: PathBuf,
        /// Output file.
        #[arg(long, default_value = "plots/qrange.png")]
        out: PathBuf,
    },
    /// Muscle-activation raster of an episode.
    Raster {
        #[command(flatten)]
        episode: EpisodeArgs,
        /// Show outputs binarized at 0.5.
        #[arg(long)]
        binary: bool,
        /// Add a strip of pattern ranks in this library.
        #[arg(long)]
        library: Option<PathBuf>,
        /// At most this many decisions.
        #[arg(long)]
        steps: Option<usize>,
        /// Output file.
        #[arg(long, default_value = "plots/raster.png")]
        out: PathBuf,
    },
    /// Return and distance vs env steps (mean and band across seeds) of one or more runs.
    Curves {
        /// Run folders.
        #[arg(required = true)]
        runs: Vec<PathBuf>,
        /// Output file.
        #[arg(long, default_value = "plots/curves.png")]
        out: PathBuf,
    },
    /// Expected unique patterns against sample size, per source and pooled, with the paper's
    /// 214 patterns in ~1000 steps marked.
    Rarefaction {
        /// Library file.
        #[arg(long)]
        library: PathBuf,
        /// Output file.
        #[arg(long, default_value = "plots/rarefaction.png")]
        out: PathBuf,
    },
    /// The pattern table as Markdown and CSV.
    Table {
        /// Library file.
        #[arg(long)]
        library: PathBuf,
        #[command(flatten)]
        view: ViewArgs,
        /// Only the K most frequent rows.
        #[arg(long)]
        top: Option<usize>,
        /// Output (.md; the .csv is written beside it).
        #[arg(long, default_value = "plots/patterns.md")]
        out: PathBuf,
    },
    /// Stick-figure filmstrip of an episode, and an animated GIF.
    Gait {
        #[command(flatten)]
        episode: EpisodeArgs,
        /// Frames in the strip.
        #[arg(long, default_value_t = 8)]
        frames: usize,
        /// Output strip.
        #[arg(long, default_value = "plots/gait.png")]
        out: PathBuf,
        /// Also write an animated GIF here.
        #[arg(long)]
        gif: Option<PathBuf>,
    },
}

pub(super) fn cmd_plot(c: PlotCmd) -> Result<()> {
    use musclepat::figures;
    let out = match c {
        PlotCmd::Pareto { library, view, out } => {
            figures::pareto::plot(&PatternLibrary::load(&library)?, view.view(), &out)?;
            out
        }
        PlotCmd::Qrange { episode, library, out } => {
            let lib = PatternLibrary::load(&library)?;
            let t = figures::episode::trace(&first_agent(&episode.run)?, episode.seed, Some(&lib), false)
                .with_context(|| format!("library {}", library.display()))?;
            figures::qrange::plot(&t, &out)?;
            out
        }
        PlotCmd::Raster {
            episode,
            binary,
            library,
            steps,
            out,
        } => {
            let lib = library.as_ref().map(|l| PatternLibrary::load(l)).transpose()?;
            let t = figures::episode::trace(&first_agent(&episode.run)?, episode.seed, None, false)?;
            let opts = figures::raster::RasterOptions {
                binary: binary.then_some(0.5),
                max_steps: steps,
            };
            figures::raster::plot(&t, lib.as_ref(), &opts, &out)?;
            out
        }
        PlotCmd::Rarefaction { library, out } => {
            figures::rarefaction::plot(&PatternLibrary::load(&library)?, &out)?;
            out
        }
        PlotCmd::Curves { runs, out } => {
            figures::curves::plot(&runs, &out)?;
            out
        }
        PlotCmd::Table { library, view, top, out } => {
            let (md, csv) = figures::table::write(&PatternLibrary::load(&library)?, view.view(), top, &out)?;
            println!("wrote {}", csv.display());
            md
        }
        PlotCmd::Gait { episode, frames, out, gif } => {
            let t = figures::episode::trace(&first_agent(&episode.run)?, episode.seed, None, true)?;
            figures::gait::strip(&t, frames, &out)?;
            if let Some(g) = gif {
                figures::gait::gif(&t, 2, &g)?;
                println!("wrote {}", g.display());
            }
            out
        }
    };
    println!("wrote {}", out.display());
    Ok(())
}
