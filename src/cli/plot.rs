//! `musclepat plot`: the figures.

use super::*;

#[derive(Args)]
pub(super) struct EpisodeArgs {
    /// Agent folder (or a run folder: its first agent).
    #[arg(long = "run", value_name = "DIR", required_unless_present = "run_dir")]
    run: Option<PathBuf>,
    /// The agent folder given without `--run`.
    #[arg(id = "run_dir", value_name = "DIR", conflicts_with = "run", hide = true)]
    run_dir: Option<PathBuf>,
    /// Episode seed (offset from the evaluation seeds).
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

impl EpisodeArgs {
    /// The agent folder: `--run`'s (or the positional one), a run folder's first agent.
    fn agent(&self) -> Result<PathBuf> {
        first_agent(&one_path(self.run.clone(), self.run_dir.clone(), "--run DIR")?)
    }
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
        /// Run folders (or each as `--run DIR`).
        #[arg(required_unless_present = "run_flags")]
        runs: Vec<PathBuf>,
        /// A run folder (repeatable), as the positional folders.
        #[arg(long = "run", value_name = "DIR")]
        run_flags: Vec<PathBuf>,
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
            let t = figures::episode::trace(&episode.agent()?, episode.seed, Some(&lib), false)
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
            let t = figures::episode::trace(&episode.agent()?, episode.seed, None, false)?;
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
        PlotCmd::Curves { runs, run_flags, out } => {
            let runs: Vec<PathBuf> = runs.into_iter().chain(run_flags).collect();
            figures::curves::plot(&runs, &out)?;
            out
        }
        PlotCmd::Table { library, view, top, out } => {
            let (md, csv) = figures::table::write(&PatternLibrary::load(&library)?, view.view(), top, &out)?;
            println!("wrote {}", csv.display());
            md
        }
        PlotCmd::Gait { episode, frames, out, gif } => {
            let t = figures::episode::trace(&episode.agent()?, episode.seed, None, true)?;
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
