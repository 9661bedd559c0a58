//! The pattern library: which patterns occurred, how often, where; its views, statistics, merge
//! and file format.

use super::pattern::{Pattern, binarize};
use crate::run::Expansion;
use anyhow::{Context, Result, bail};
use hashbrown::HashMap;
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// `format` field of a library file.
pub const FORMAT: &str = "musclepat-pattern-library";
/// `version` field of a library file.
pub const VERSION: u32 = 1;
/// Outputs within this distance of 0 or 1 count as saturated.
pub const SATURATION_MARGIN: f32 = 0.05;

/// Where counted steps came from: a trained agent or a file of recorded excitations.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Source {
    /// Unique key of the source inside a library (e.g. `run:runs/x/seed_0@checkpoint`).
    pub id: String,
    /// `run` (a trained agent), `actions` (a CSV of excitations) or `paper` (printed figures).
    pub kind: String,
    /// Run folder or file.
    pub path: String,
    /// Checkpoint file the actor came from.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub checkpoint: Option<String>,
    /// The agent's training seed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// Environment name.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub env: Option<String>,
    /// Runner difficulty of the harvest episodes.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub difficulty: Option<u32>,
    /// Env steps each actor output was held (action repeat).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub action_repeat: Option<usize>,
    /// What one counted step is: a decision (absent: decision, as files before the field) or
    /// a control step (each decision counted `action_repeat` times, the paper's unit).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub unit: Option<StepUnit>,
    /// Episodes (or CSV files) harvested.
    pub episodes: u64,
    /// Steps (decisions) counted from this source.
    pub steps: u64,
}

impl Source {
    /// A source with no run details yet (fill in the optional fields as known).
    pub fn new(id: impl Into<String>, kind: impl Into<String>, path: impl Into<String>) -> Self {
        Self {
            id: id.into(),
            kind: kind.into(),
            path: path.into(),
            checkpoint: None,
            seed: None,
            env: None,
            difficulty: None,
            action_repeat: None,
            unit: None,
            episodes: 0,
            steps: 0,
        }
    }
}

/// Steps of one pattern from one source, and the episodes it occurred in.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SourceCount {
    /// Steps.
    pub steps: u64,
    /// Episode indices (within the source) where it occurred.
    pub episodes: BTreeSet<u32>,
    /// Steps in each of those episodes (harvests since per-episode statistics; empty in
    /// files written before them).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub per_episode: BTreeMap<u32, u64>,
}

/// One pattern's counts.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct PatternEntry {
    /// Steps on which it was the binarized output.
    pub count: u64,
    /// Per source id.
    pub sources: BTreeMap<String, SourceCount>,
}

/// How saturated the raw actor outputs were: per muscle, how many outputs lay within
/// [`SATURATION_MARGIN`] of 0 or 1.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Saturation {
    /// Output vectors seen.
    pub outputs: u64,
    /// Per muscle: outputs within the margin of 0 or 1.
    pub near_binary: Vec<u64>,
}

impl Saturation {
    /// Fraction of all outputs within the margin of 0 or 1.
    pub fn fraction(&self) -> f64 {
        let n = self.outputs * self.near_binary.len() as u64;
        if n == 0 {
            0.0
        } else {
            self.near_binary.iter().sum::<u64>() as f64 / n as f64
        }
    }
    /// Per-muscle fractions.
    pub fn per_muscle(&self) -> Vec<f64> {
        self.near_binary.iter().map(|&c| c as f64 / self.outputs.max(1) as f64).collect()
    }
}

/// Which counts a table or statistic is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum View {
    /// Full patterns as they occurred.
    #[default]
    Raw,
    /// A pattern and its mirror (legs swapped) counted together, under the more frequent one.
    Folded,
    /// Per-leg halves: each step counts its two legs' patterns.
    Legs,
}

/// A row of a ranked table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Ranked {
    /// 1-based rank.
    pub id: usize,
    /// Text form (per-leg width for [`View::Legs`]).
    pub pattern: String,
    /// Occurrences.
    pub count: u64,
    /// Share of all counted steps (%).
    pub percent: f64,
    /// Cumulative share up to this row (%).
    pub cumulative_percent: f64,
}

/// A rank-frequency fit `log count = c - exponent * log rank` (least squares on log-log).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PowerLawFit {
    /// The exponent (Zipf's s; a Pareto tail index is 1/s).
    pub exponent: f64,
    /// Intercept `c` (natural log of the fitted top count).
    pub intercept: f64,
    /// Coefficient of determination of the log-log fit.
    pub r_squared: f64,
    /// Points fitted.
    pub points: usize,
}

/// Summary statistics of a library (`musclepat patterns stats`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LibraryStats {
    /// Steps counted.
    pub total_steps: u64,
    /// Unique patterns.
    pub unique: usize,
    /// Unique after folding mirrors.
    pub folded_unique: usize,
    /// Unique per-leg patterns (both legs pooled).
    pub legs_unique: usize,
    /// Patterns seen exactly once.
    pub singletons: usize,
    /// Share of steps covered by the 8 most frequent patterns (fraction).
    pub top8_share: f64,
    /// Rank-frequency exponent of the raw counts (least squares on log-log).
    pub pareto_exponent: Option<f64>,
    /// R^2 of that fit.
    pub pareto_r_squared: Option<f64>,
    /// Fraction of raw actor outputs within 0.05 of 0 or 1 (when outputs were seen).
    pub saturation: Option<f64>,
    /// Per-muscle saturation.
    pub saturation_per_muscle: Option<Vec<f64>>,
    /// Whether the library lists only part of what was counted (e.g. a printed top 8).
    pub partial: bool,
}

/// A statistic's mean and standard deviation over episodes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MeanStd {
    /// Mean.
    pub mean: f64,
    /// Standard deviation (population).
    pub std: f64,
}

/// [`LibraryStats`] over single episodes ([`PatternLibrary::per_episode_stats`]).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PerEpisode {
    /// Episodes (a source's episode each).
    pub episodes: usize,
    /// Steps per episode.
    pub steps: MeanStd,
    /// Unique patterns.
    pub unique: MeanStd,
    /// Unique after folding mirrors.
    pub folded_unique: MeanStd,
    /// Unique per-leg patterns.
    pub legs_unique: MeanStd,
    /// Patterns seen once in the episode.
    pub singletons: MeanStd,
    /// Share of the episode's 8 most frequent patterns.
    pub top8_share: MeanStd,
    /// Rank-frequency exponent (episodes with 3 or more patterns).
    pub pareto_exponent: MeanStd,
}

/// The unit a sample size is given in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Default, clap::ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum StepUnit {
    /// Env control steps (the paper's unit): with action repeat r, r of them per decision.
    #[default]
    ControlStep,
    /// Agent decisions (what a library counts).
    Decision,
}

/// A library's statistics rarefied to a sample of a given size
/// ([`PatternLibrary::at_steps`]).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AtSteps {
    /// The sample size asked for ...
    pub at_steps: u64,
    /// ... in this unit.
    pub unit: StepUnit,
    /// The same sample in the library's counted steps (decisions unless it counts control
    /// steps).
    pub decisions: u64,
    /// Expected unique patterns in a sample of that size (Hurlbert's formula, exact).
    pub unique_at_steps: f64,
    /// Expected share of the sample's 8 most frequent patterns (mean of 200 seeded samples).
    pub top8_share_at_steps: f64,
    /// Expected unique patterns in a sample of that size from each source alone.
    pub unique_at_steps_by_source: BTreeMap<String, f64>,
}

/// Counts of binary muscle patterns across runs.
///
/// ```
/// use musclepat::harvest::{PatternLibrary, Source};
///
/// let muscles: Vec<String> = (0..4).map(|i| format!("m{i}")).collect();
/// let mut lib = PatternLibrary::new(muscles, 0.5)?;
/// lib.add_source(Source::new("run:a", "run", "runs/a"))?;
/// // Each output vector is binarized at the threshold and counted.
/// lib.record("run:a", 0, &[0.9, 0.1, 0.8, 0.2])?;
/// lib.record("run:a", 0, &[1.0, 0.0, 0.6, 0.4])?;
/// let p = lib.record("run:a", 0, &[0.0, 1.0, 0.0, 1.0])?;
/// assert_eq!((lib.len(), lib.total_steps(), lib.count(&p)), (2, 3, 1));
/// // Libraries merge exactly, and round-trip through their JSON format.
/// let back = PatternLibrary::from_json(&lib.to_json()?)?;
/// assert_eq!(back, lib);
/// # Ok::<(), anyhow::Error>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct PatternLibrary {
    muscles: Vec<String>,
    threshold: f32,
    partial: bool,
    note: String,
    total_steps: u64,
    counts: HashMap<Pattern, PatternEntry>,
    sources: BTreeMap<String, Source>,
    saturation: Option<Saturation>,
}

impl PatternLibrary {
    /// An empty library over these muscles (an even number, at most 32), binarizing at
    /// `threshold`.
    pub fn new(muscles: Vec<String>, threshold: f32) -> Result<Self> {
        Pattern::new(0, muscles.len()).context("pattern library muscles")?;
        if !(threshold > 0.0 && threshold < 1.0) {
            bail!("pattern library threshold {threshold}: must lie strictly between 0 and 1");
        }
        Ok(Self {
            muscles,
            threshold,
            partial: false,
            note: String::new(),
            total_steps: 0,
            counts: HashMap::new(),
            sources: BTreeMap::new(),
            saturation: None,
        })
    }

    /// Muscle names (pattern bit order).
    pub fn muscles(&self) -> &[String] {
        &self.muscles
    }
    /// Pattern width.
    pub fn width(&self) -> usize {
        self.muscles.len()
    }
    /// Binarization threshold.
    pub fn threshold(&self) -> f32 {
        self.threshold
    }
    /// Steps counted (for a partial library: the denominator of its shares).
    pub fn total_steps(&self) -> u64 {
        self.total_steps
    }
    /// Unique patterns.
    pub fn len(&self) -> usize {
        self.counts.len()
    }
    /// Whether no pattern was counted.
    pub fn is_empty(&self) -> bool {
        self.counts.is_empty()
    }
    /// Whether the library lists only part of its steps.
    pub fn is_partial(&self) -> bool {
        self.partial
    }
    /// Free-text note.
    pub fn note(&self) -> &str {
        &self.note
    }
    /// Sources by id.
    pub fn sources(&self) -> &BTreeMap<String, Source> {
        &self.sources
    }
    /// Saturation of the raw outputs, when they were seen.
    pub fn saturation(&self) -> Option<&Saturation> {
        self.saturation.as_ref()
    }
    /// Occurrences of a pattern.
    pub fn count(&self, p: &Pattern) -> u64 {
        self.counts.get(p).map_or(0, |e| e.count)
    }
    /// One pattern's entry.
    pub fn entry(&self, p: &Pattern) -> Option<&PatternEntry> {
        self.counts.get(p)
    }

    /// Register where the next steps come from (its `steps`/`episodes` are added to on
    /// [`Self::record`]). A source id already present is an error: counting it twice would
    /// double its steps.
    pub fn add_source(&mut self, mut source: Source) -> Result<()> {
        if self.sources.contains_key(&source.id) {
            bail!("pattern library already has a source {:?}", source.id);
        }
        source.steps = 0;
        source.episodes = 0;
        self.sources.insert(source.id.clone(), source);
        Ok(())
    }

    /// Count one step of raw outputs (binarized at the library's threshold) from `source`'s
    /// episode `episode`; also tallies saturation. Returns the pattern.
    pub fn record(&mut self, source: &str, episode: u32, outputs: &[f32]) -> Result<Pattern> {
        self.record_steps(source, episode, outputs, 1)
    }

    /// [`Self::record`] counted as `steps` steps (a decision held for `steps` control steps).
    pub fn record_steps(&mut self, source: &str, episode: u32, outputs: &[f32], steps: u64) -> Result<Pattern> {
        if outputs.len() != self.width() {
            bail!("{} outputs for a library of {} muscles", outputs.len(), self.width());
        }
        let p = binarize(outputs, self.threshold)?;
        let src = self
            .sources
            .get_mut(source)
            .with_context(|| format!("pattern library has no source {source:?}; add_source first"))?;
        src.steps += steps;
        src.episodes = src.episodes.max(u64::from(episode) + 1);
        let sat = self.saturation.get_or_insert_with(|| Saturation {
            outputs: 0,
            near_binary: vec![0; outputs.len()],
        });
        sat.outputs += 1;
        for (n, &x) in sat.near_binary.iter_mut().zip(outputs) {
            if x <= SATURATION_MARGIN || x >= 1.0 - SATURATION_MARGIN {
                *n += 1;
            }
        }
        self.add_count(p, source, episode, steps);
        Ok(p)
    }

    fn add_count(&mut self, p: Pattern, source: &str, episode: u32, n: u64) {
        let e = self.counts.entry(p).or_default();
        e.count += n;
        let sc = e.sources.entry(source.to_string()).or_default();
        sc.steps += n;
        sc.episodes.insert(episode);
        *sc.per_episode.entry(episode).or_default() += n;
        self.total_steps += n;
    }

    /// Merge another library into a new one: counts, sources and saturation add up. The
    /// operation is commutative and associative, so harvests from different machines combine
    /// exactly in any order. Muscles and threshold must agree, and a source may appear in only
    /// one of the two.
    pub fn merge(&self, other: &Self) -> Result<Self> {
        let mut out = self.clone();
        out.merge_from(other)?;
        Ok(out)
    }

    /// In-place [`Self::merge`].
    pub fn merge_from(&mut self, other: &Self) -> Result<()> {
        self.merge_impl(other, false)
    }

    /// Merge parts of one harvest that share sources (one agent's episodes split over
    /// threads): a shared source's steps add up and its episode count is the larger one
    /// (episode indices are absolute).
    pub(crate) fn absorb(&mut self, other: &Self) -> Result<()> {
        self.merge_impl(other, true)
    }

    fn merge_impl(&mut self, other: &Self, shared_sources: bool) -> Result<()> {
        if self.muscles != other.muscles {
            bail!("cannot merge pattern libraries over different muscles");
        }
        if self.threshold != other.threshold {
            bail!(
                "cannot merge pattern libraries binarized at {} and {}",
                self.threshold,
                other.threshold
            );
        }
        let units: BTreeSet<StepUnit> = self
            .sources
            .values()
            .chain(other.sources.values())
            .filter(|s| s.kind == "run")
            .map(|s| s.unit.unwrap_or(StepUnit::Decision))
            .collect();
        if units.len() > 1 {
            bail!("cannot merge pattern libraries counted per decision and per control step");
        }
        if !shared_sources && let Some(id) = other.sources.keys().find(|k| self.sources.contains_key(*k)) {
            bail!("both pattern libraries count source {id:?}: merging would count it twice");
        }
        for (k, v) in &other.sources {
            match self.sources.get_mut(k) {
                Some(mine) => {
                    mine.steps += v.steps;
                    mine.episodes = mine.episodes.max(v.episodes);
                }
                None => {
                    self.sources.insert(k.clone(), v.clone());
                }
            }
        }
        for (p, e) in &other.counts {
            let mine = self.counts.entry(*p).or_default();
            mine.count += e.count;
            for (k, sc) in &e.sources {
                let m = mine.sources.entry(k.clone()).or_default();
                m.steps += sc.steps;
                m.episodes.extend(sc.episodes.iter().copied());
                for (ep, c) in &sc.per_episode {
                    *m.per_episode.entry(*ep).or_default() += c;
                }
            }
        }
        self.total_steps += other.total_steps;
        self.partial |= other.partial;
        if !other.note.is_empty() && self.note != other.note {
            // Notes are joined in sorted order, so the merge stays commutative.
            let mut notes: Vec<&str> = self
                .note
                .split(" | ")
                .chain(other.note.split(" | "))
                .filter(|s| !s.is_empty())
                .collect();
            notes.sort_unstable();
            notes.dedup();
            self.note = notes.join(" | ");
        }
        self.saturation = match (self.saturation.take(), &other.saturation) {
            (Some(a), Some(b)) => Some(Saturation {
                outputs: a.outputs + b.outputs,
                near_binary: a.near_binary.iter().zip(&b.near_binary).map(|(x, y)| x + y).collect(),
            }),
            (a, b) => a.or_else(|| b.clone()),
        };
        Ok(())
    }

    /// Counts in a view, most frequent first (ties by text).
    pub fn view_counts(&self, view: View) -> Vec<(String, u64)> {
        let mut m: HashMap<String, u64> = HashMap::new();
        for (p, e) in &self.counts {
            match view {
                View::Raw => *m.entry(p.to_string()).or_default() += e.count,
                View::Folded => {
                    // Labelled by the member of the pair that occurred more (ties: the
                    // canonical one), so the table never shows a pattern nobody produced.
                    let other = self.count(&p.mirror());
                    let label = if e.count > other || (e.count == other && *p == p.canonical()) {
                        *p
                    } else {
                        p.mirror()
                    };
                    *m.entry(label.to_string()).or_default() += e.count;
                }
                View::Legs => {
                    let s = p.to_string();
                    let (a, b) = s.split_at(p.per_leg());
                    *m.entry(a.to_string()).or_default() += e.count;
                    *m.entry(b.to_string()).or_default() += e.count;
                }
            }
        }
        let mut v: Vec<(String, u64)> = m.into_iter().collect();
        v.sort_by(|a, b| b.1.cmp(&a.1).then_with(|| a.0.cmp(&b.0)));
        v
    }

    /// The paper-style table of a view: rank, pattern, share and cumulative share.
    pub fn ranked(&self, view: View) -> Vec<Ranked> {
        let denom = (self.total_steps * if view == View::Legs { 2 } else { 1 }).max(1) as f64;
        let mut cum = 0.0;
        self.view_counts(view)
            .into_iter()
            .enumerate()
            .map(|(i, (pattern, count))| {
                let percent = 100.0 * count as f64 / denom;
                cum += percent;
                Ranked {
                    id: i + 1,
                    pattern,
                    count,
                    percent,
                    cumulative_percent: cum,
                }
            })
            .collect()
    }

    /// Share of counted steps covered by the `k` most frequent patterns of a view (fraction).
    pub fn top_share(&self, view: View, k: usize) -> f64 {
        let denom = (self.total_steps * if view == View::Legs { 2 } else { 1 }).max(1) as f64;
        self.view_counts(view).iter().take(k).map(|(_, c)| *c as f64).sum::<f64>() / denom
    }

    /// Least-squares fit of `log count` against `log rank` (needs 3 or more distinct patterns).
    pub fn power_law_fit(&self, view: View) -> Option<PowerLawFit> {
        let counts = self.view_counts(view);
        if counts.len() < 3 {
            return None;
        }
        let n = counts.len();
        let a = nalgebra::DMatrix::from_fn(n, 2, |i, j| if j == 0 { 1.0 } else { ((i + 1) as f64).ln() });
        let y = nalgebra::DVector::from_iterator(n, counts.iter().map(|(_, c)| (*c as f64).ln()));
        let coef = a.clone().svd(true, true).solve(&y, 1e-12).ok()?;
        let fitted = &a * &coef;
        let mean = y.mean();
        let ss_tot: f64 = y.iter().map(|v| (v - mean).powi(2)).sum();
        let ss_res: f64 = y.iter().zip(fitted.iter()).map(|(v, f)| (v - f).powi(2)).sum();
        Some(PowerLawFit {
            exponent: -coef[1],
            intercept: coef[0],
            r_squared: if ss_tot > 0.0 { 1.0 - ss_res / ss_tot } else { 1.0 },
            points: n,
        })
    }

    /// Each statistic of [`Self::stats`] over single episodes (one source's one episode), as
    /// a mean and a standard deviation; None when the library has no per-episode counts (a
    /// file from before them, or printed figures).
    pub fn per_episode_stats(&self) -> Option<PerEpisode> {
        let mut episodes: BTreeMap<(String, u32), Vec<(Pattern, u64)>> = BTreeMap::new();
        for (p, e) in &self.counts {
            for (id, sc) in &e.sources {
                if sc.per_episode.is_empty() {
                    return None;
                }
                for (&ep, &c) in &sc.per_episode {
                    episodes.entry((id.clone(), ep)).or_default().push((*p, c));
                }
            }
        }
        if episodes.is_empty() {
            return None;
        }
        let stats: Vec<LibraryStats> = episodes
            .into_values()
            .map(|rows| {
                let mut one = Self::new(self.muscles.clone(), self.threshold).expect("valid muscles and threshold");
                one.sources.insert("episode".into(), Source::new("episode", "episode", ""));
                for (p, c) in rows {
                    one.add_count(p, "episode", 0, c);
                }
                one.stats()
            })
            .collect();
        let summary = |f: &dyn Fn(&LibraryStats) -> Option<f64>| {
            let v: Vec<f64> = stats.iter().filter_map(f).collect();
            let n = v.len().max(1) as f64;
            let mean = v.iter().sum::<f64>() / n;
            let std = (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt();
            MeanStd { mean, std }
        };
        Some(PerEpisode {
            episodes: stats.len(),
            steps: summary(&|s| Some(s.total_steps as f64)),
            unique: summary(&|s| Some(s.unique as f64)),
            folded_unique: summary(&|s| Some(s.folded_unique as f64)),
            legs_unique: summary(&|s| Some(s.legs_unique as f64)),
            singletons: summary(&|s| Some(s.singletons as f64)),
            top8_share: summary(&|s| Some(s.top8_share)),
            pareto_exponent: summary(&|s| s.pareto_exponent),
        })
    }

    /// Per-pattern step counts, of one source (`Some(id)`) or pooled, largest first (an
    /// order that does not depend on the map's, so seeded samples of it reproduce).
    pub fn counts_of(&self, source: Option<&str>) -> Vec<u64> {
        let mut v: Vec<u64> = self
            .counts
            .values()
            .map(|e| match source {
                Some(id) => e.sources.get(id).map_or(0, |s| s.steps),
                None => e.count,
            })
            .filter(|&c| c > 0)
            .collect();
        v.sort_unstable_by(|a, b| b.cmp(a));
        v
    }

    /// Statistics of a sample of `steps` drawn from this library ([`super::rarefaction`]).
    /// In control steps, each decision holds for its sources' action repeat, which must then
    /// be one value; a partial library has no sample to draw from.
    pub fn at_steps(&self, steps: u64, unit: StepUnit) -> Result<AtSteps> {
        if self.partial {
            bail!("a partial library lists only some of its steps: it cannot be rarefied");
        }
        if steps == 0 {
            bail!("a sample of 0 steps");
        }
        let counted: BTreeSet<StepUnit> = self.sources.values().map(|s| s.unit.unwrap_or(StepUnit::Decision)).collect();
        let repeats: BTreeSet<usize> = self.sources.values().map(|s| s.action_repeat.unwrap_or(1)).collect();
        // Library steps per requested step (decisions counted, control steps asked: 1/r).
        let repeat = match (unit, counted.first().copied().unwrap_or(StepUnit::Decision)) {
            (a, b) if a == b => 1,
            _ if repeats.len() > 1 => bail!("sources with action repeats {repeats:?}: give the sample in the library's unit"),
            (StepUnit::ControlStep, _) => repeats.first().copied().unwrap_or(1) as u64,
            (StepUnit::Decision, _) => bail!("the library counts control steps: give the sample in control steps"),
        };
        let decisions = steps.div_ceil(repeat).max(1);
        let counts = self.counts_of(None);
        Ok(AtSteps {
            at_steps: steps,
            unit,
            decisions,
            unique_at_steps: super::rarefaction::expected_unique(&counts, decisions),
            unique_at_steps_by_source: self
                .sources
                .keys()
                .map(|id| {
                    (
                        id.clone(),
                        super::rarefaction::expected_unique(&self.counts_of(Some(id)), decisions),
                    )
                })
                .collect(),
            top8_share_at_steps: super::rarefaction::expected_top_share(&counts, decisions, 8, 200)?,
        })
    }

    /// Summary statistics.
    pub fn stats(&self) -> LibraryStats {
        let fit = self.power_law_fit(View::Raw);
        LibraryStats {
            total_steps: self.total_steps,
            unique: self.counts.len(),
            folded_unique: self.view_counts(View::Folded).len(),
            legs_unique: self.view_counts(View::Legs).len(),
            singletons: self.counts.values().filter(|e| e.count == 1).count(),
            top8_share: self.top_share(View::Raw, 8),
            pareto_exponent: fit.map(|f| f.exponent),
            pareto_r_squared: fit.map(|f| f.r_squared),
            saturation: self.saturation.as_ref().map(Saturation::fraction),
            saturation_per_muscle: self.saturation.as_ref().map(Saturation::per_muscle),
            partial: self.partial,
        }
    }
    /// Where an agent's decisions came from: for `used` (patterns with the decisions that
    /// executed each), the share of decisions on patterns found in only one source (per
    /// source id), in several (`"shared"`), and in none (`"not in library"`). Shares sum to 1.
    pub fn source_shares(&self, used: &[(Pattern, u64)]) -> BTreeMap<String, f64> {
        let total: u64 = used.iter().map(|(_, n)| n).sum();
        let mut shares: BTreeMap<String, f64> = BTreeMap::new();
        for (p, n) in used {
            let key = match self.counts.get(p).map(|e| e.sources.keys().collect::<Vec<_>>()) {
                None => "not in library".to_string(),
                Some(ids) if ids.len() == 1 => ids[0].clone(),
                Some(_) => "shared".to_string(),
            };
            *shares.entry(key).or_default() += *n as f64 / total.max(1) as f64;
        }
        shares
    }

    /// Patterns, most frequent first (ties by bits).
    pub fn patterns(&self) -> Vec<Pattern> {
        let mut v: Vec<(Pattern, u64)> = self.counts.iter().map(|(p, e)| (*p, e.count)).collect();
        v.sort_by(|a, b| b.1.cmp(&a.1).then_with(|| a.0.cmp(&b.0)));
        v.into_iter().map(|(p, _)| p).collect()
    }

    /// An action set for the DQN stage: the `top` most frequent patterns (all when `None`),
    /// widened by `expansion`. Ordered: library patterns by frequency, then added ones by bits.
    pub fn action_set(&self, top: Option<usize>, expansion: Expansion) -> Result<Vec<Pattern>> {
        let base: Vec<Pattern> = self.patterns().into_iter().take(top.unwrap_or(usize::MAX)).collect();
        if base.is_empty() {
            bail!("the pattern library is empty: no actions");
        }
        let mut seen: BTreeSet<Pattern> = base.iter().copied().collect();
        let mut extra = BTreeSet::new();
        match expansion {
            Expansion::None => {}
            Expansion::Mirrors => {
                for p in &base {
                    if seen.insert(p.mirror()) {
                        extra.insert(p.mirror());
                    }
                }
            }
            Expansion::LegProduct => {
                let per_leg = self.width() / 2;
                let legs: BTreeSet<u32> = base.iter().flat_map(|p| [p.legs().0, p.legs().1]).collect();
                for &a in &legs {
                    for &b in &legs {
                        let p = Pattern::from_legs(a, b, per_leg)?;
                        if seen.insert(p) {
                            extra.insert(p);
                        }
                    }
                }
            }
        }
        Ok(base.into_iter().chain(extra).collect())
    }

    /// A library of printed figures: `rows` of (pattern, count) out of `total_steps`, marked
    /// partial when the rows do not add up to the total.
    pub fn from_counts(
        muscles: Vec<String>,
        threshold: f32,
        rows: &[(Pattern, u64)],
        total_steps: u64,
        source: Source,
        note: &str,
    ) -> Result<Self> {
        let mut lib = Self::new(muscles, threshold)?;
        let id = source.id.clone();
        lib.add_source(source)?;
        for (p, c) in rows {
            if p.width() != lib.width() {
                bail!("pattern {p} has {} muscles, the library {}", p.width(), lib.width());
            }
            lib.add_count(*p, &id, 0, *c);
        }
        let counted = lib.total_steps;
        if counted > total_steps {
            bail!("rows count {counted} steps, more than the total {total_steps}");
        }
        lib.partial = counted < total_steps;
        lib.total_steps = total_steps;
        let src = lib.sources.get_mut(&id).expect("just added");
        src.steps = total_steps;
        src.episodes = 1;
        // Printed totals, not a harvest: no per-episode counts to claim.
        for e in lib.counts.values_mut() {
            e.sources.values_mut().for_each(|sc| sc.per_episode.clear());
        }
        lib.note = note.to_string();
        Ok(lib)
    }

    /// Write as JSON, atomically.
    pub fn save(&self, path: &Path) -> Result<()> {
        crate::util::write_atomic(path, self.to_json()?.as_bytes())
    }

    /// The library file's JSON text ([`Self::save`] writes exactly this).
    pub fn to_json(&self) -> Result<String> {
        Ok(serde_json::to_string_pretty(&self.to_file())?)
    }

    /// Read and validate a library file; errors name the file and the offending field.
    pub fn load(path: &Path) -> Result<Self> {
        let text = crate::util::read_to_string(path)?;
        Self::from_json(&text).with_context(|| format!("{}: invalid pattern library", path.display()))
    }

    /// Parse and validate library JSON.
    pub fn from_json(text: &str) -> Result<Self> {
        let v: serde_json::Value = serde_json::from_str(text).context("not JSON")?;
        match v.get("format").and_then(|f| f.as_str()) {
            Some(FORMAT) => {}
            Some(f) => bail!("field `format`: {f:?}, expected {FORMAT:?}"),
            None => bail!("field `format`: missing (expected {FORMAT:?})"),
        }
        match v.get("version").and_then(|f| f.as_u64()) {
            Some(x) if x == u64::from(VERSION) => {}
            Some(x) => bail!("field `version`: {x}, this build reads version {VERSION}"),
            None => bail!("field `version`: missing"),
        }
        let file: LibraryFile = serde_json::from_value(v).context("fields")?;
        Self::from_file(file)
    }

    fn to_file(&self) -> LibraryFile {
        let patterns = self
            .patterns()
            .into_iter()
            .map(|p| {
                let e = &self.counts[&p];
                PatternRecord {
                    pattern: p.to_string(),
                    count: e.count,
                    sources: e.sources.clone(),
                }
            })
            .collect();
        LibraryFile {
            format: FORMAT.into(),
            version: VERSION,
            muscles: self.muscles.clone(),
            threshold: self.threshold,
            total_steps: self.total_steps,
            partial: self.partial,
            note: self.note.clone(),
            sources: self.sources.values().cloned().collect(),
            saturation: self.saturation.clone(),
            patterns,
        }
    }

    fn from_file(f: LibraryFile) -> Result<Self> {
        let mut lib = Self::new(f.muscles, f.threshold).context("fields `muscles`/`threshold`")?;
        for (i, s) in f.sources.into_iter().enumerate() {
            if lib.sources.contains_key(&s.id) {
                bail!("field `sources[{i}].id`: duplicate {:?}", s.id);
            }
            lib.sources.insert(s.id.clone(), s);
        }
        let mut counted = 0u64;
        for (i, r) in f.patterns.into_iter().enumerate() {
            let p = Pattern::parse_width(&r.pattern, lib.width()).with_context(|| format!("field `patterns[{i}].pattern`"))?;
            if r.count == 0 {
                bail!("field `patterns[{i}].count`: 0 (a listed pattern occurred at least once)");
            }
            let by_source: u64 = r.sources.values().map(|s| s.steps).sum();
            if by_source != r.count {
                bail!("field `patterns[{i}].sources`: steps add up to {by_source}, count is {}", r.count);
            }
            if let Some(k) = r.sources.keys().find(|k| !lib.sources.contains_key(*k)) {
                bail!("field `patterns[{i}].sources`: unknown source {k:?}");
            }
            for (k, sc) in &r.sources {
                if sc.per_episode.is_empty() {
                    continue;
                }
                let sum: u64 = sc.per_episode.values().sum();
                if sum != sc.steps || !sc.per_episode.keys().eq(sc.episodes.iter()) {
                    bail!(
                        "field `patterns[{i}].sources.{k}.per_episode`: must count `steps` ({}) over exactly `episodes`",
                        sc.steps
                    );
                }
            }
            if lib.counts.contains_key(&p) {
                bail!("field `patterns[{i}].pattern`: {} listed twice", r.pattern);
            }
            counted += r.count;
            lib.counts.insert(
                p,
                PatternEntry {
                    count: r.count,
                    sources: r.sources,
                },
            );
        }
        if counted > f.total_steps || (!f.partial && counted != f.total_steps) {
            bail!(
                "field `total_steps`: {} but the patterns count {counted}{}",
                f.total_steps,
                if f.partial { "" } else { " (and `partial` is false)" }
            );
        }
        if let Some(s) = &f.saturation {
            if s.near_binary.len() != lib.width() {
                bail!(
                    "field `saturation.near_binary`: {} entries for {} muscles",
                    s.near_binary.len(),
                    lib.width()
                );
            }
            if let Some(i) = s.near_binary.iter().position(|&c| c > s.outputs) {
                bail!(
                    "field `saturation.near_binary[{i}]`: more than `saturation.outputs` ({})",
                    s.outputs
                );
            }
        }
        lib.total_steps = f.total_steps;
        lib.partial = f.partial;
        lib.note = f.note;
        lib.saturation = f.saturation;
        Ok(lib)
    }
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct PatternRecord {
    pattern: String,
    count: u64,
    #[serde(default)]
    sources: BTreeMap<String, SourceCount>,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct LibraryFile {
    format: String,
    version: u32,
    muscles: Vec<String>,
    threshold: f32,
    total_steps: u64,
    #[serde(default)]
    partial: bool,
    #[serde(default)]
    note: String,
    #[serde(default)]
    sources: Vec<Source>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    saturation: Option<Saturation>,
    patterns: Vec<PatternRecord>,
}
