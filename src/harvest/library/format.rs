//! The library's file format (`musclepat-pattern-library`, version 1, JSON): save, load, and
//! the checks that name a bad file's field.

use super::*;

impl PatternLibrary {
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
