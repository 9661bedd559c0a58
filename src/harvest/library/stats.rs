//! The library's views and statistics: counts per view, ranks, the power-law fit, per-episode
//! figures, rarefaction to a sample size, shares of decisions by source.

use super::*;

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

impl PatternLibrary {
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

    /// Statistics of a sample of `steps` drawn from this library ([`crate::harvest::rarefaction`]).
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
            unique_at_steps: crate::harvest::rarefaction::expected_unique(&counts, decisions),
            unique_at_steps_by_source: self
                .sources
                .keys()
                .map(|id| {
                    (
                        id.clone(),
                        crate::harvest::rarefaction::expected_unique(&self.counts_of(Some(id)), decisions),
                    )
                })
                .collect(),
            top8_share_at_steps: crate::harvest::rarefaction::expected_top_share(&counts, decisions, 8, 200)?,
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
}
