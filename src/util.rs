//! Small shared helpers: atomic writes, seeded RNG, CSV helpers.

use anyhow::{Context, Result};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::io::Write;
use std::path::{Path, PathBuf};

/// The project's RNG: seedable, serialisable (checkpoints store its state), fast.
pub type Rng = ChaCha8Rng;

/// A seeded RNG; `stream` separates independent uses of one seed (init, noise, env, ...).
pub fn rng(seed: u64, stream: u64) -> Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(stream);
    r
}

/// Write `bytes` to `path` atomically: a temp file in the same folder, fsync, rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let name = path.file_name().context("path has no file name")?.to_string_lossy();
    let tmp = dir.join(format!(".{name}.tmp{}", std::process::id()));
    {
        let mut f = std::fs::File::create(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
        f.write_all(bytes)?;
        f.sync_all()?;
    }
    std::fs::rename(&tmp, path).with_context(|| format!("renaming {} -> {}", tmp.display(), path.display()))?;
    Ok(())
}

/// Write a folder of files as one unit (a checkpoint, `best/`): `fill` writes them into a
/// fresh hidden sibling, which then replaces `dir` by two renames. A crash at any instant
/// leaves the old folder or the new one whole, never a mix ([`recover_folder`] finishes an
/// interrupted swap).
pub fn write_folder_atomic(dir: &Path, fill: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    let (new, old) = (swap_sibling(dir, "new")?, swap_sibling(dir, "old")?);
    if new.exists() {
        std::fs::remove_dir_all(&new).with_context(|| format!("removing {}", new.display()))?;
    }
    std::fs::create_dir_all(&new).with_context(|| format!("creating {}", new.display()))?;
    fill(&new)?;
    recover_folder(dir)?;
    if dir.exists() {
        std::fs::rename(dir, &old).with_context(|| format!("renaming {} -> {}", dir.display(), old.display()))?;
    }
    std::fs::rename(&new, dir).with_context(|| format!("renaming {} -> {}", new.display(), dir.display()))?;
    if let Some(parent) = dir.parent().filter(|p| !p.as_os_str().is_empty()) {
        // The renames are durable once the parent folder is.
        std::fs::File::open(parent).and_then(|f| f.sync_all()).ok();
    }
    recover_folder(dir)
}

/// Finish a [`write_folder_atomic`] that a crash interrupted: between its two renames only
/// the old copy exists (it becomes `dir` again); after them a leftover old copy is removed.
pub fn recover_folder(dir: &Path) -> Result<()> {
    let old = swap_sibling(dir, "old")?;
    if old.exists() {
        if dir.exists() {
            std::fs::remove_dir_all(&old).with_context(|| format!("removing {}", old.display()))?;
        } else {
            std::fs::rename(&old, dir).with_context(|| format!("renaming {} -> {}", old.display(), dir.display()))?;
        }
    }
    Ok(())
}

fn swap_sibling(dir: &Path, tag: &str) -> Result<PathBuf> {
    let name = dir
        .file_name()
        .with_context(|| format!("{}: a folder path needs a name", dir.display()))?;
    Ok(dir.with_file_name(format!(".{}.{tag}", name.to_string_lossy())))
}

/// For `skip_serializing_if`: a switch left at its default `true` stays out of saved configs.
pub fn is_true(b: &bool) -> bool {
    *b
}

/// For `skip_serializing_if`: a scale left at its default 1.0 stays out of saved configs.
pub fn is_unit(x: &f64) -> bool {
    *x == 1.0
}

/// For `skip_serializing_if`: a count left at 0 (off) stays out of saved configs.
pub fn is_zero<T: Default + PartialEq>(x: &T) -> bool {
    *x == T::default()
}

/// For `skip_serializing_if`: a value left at 0.0 (off) stays out of saved configs.
pub fn is_zero_f64(x: &f64) -> bool {
    *x == 0.0
}

/// Read a whole file, naming it on error.
pub fn read_to_string(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))
}

/// Read a CSV of numbers (with or without a header row) into rows.
pub fn read_number_rows(path: &Path) -> Result<Vec<Vec<f32>>> {
    Ok(read_number_lines(path)?.into_iter().map(|(_, r)| r).collect())
}

/// [`read_number_rows`] with each row's line number in the file (from 1).
pub fn read_number_lines(path: &Path) -> Result<Vec<(usize, Vec<f32>)>> {
    let text = read_to_string(path)?;
    let mut rows = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let parsed: std::result::Result<Vec<f32>, _> = line.split(',').map(|s| s.trim().parse::<f32>()).collect();
        match parsed {
            Ok(r) => rows.push((i + 1, r)),
            Err(_) if i == 0 => continue, // header
            Err(e) => anyhow::bail!("{}: line {}: not a number row ({e}): {line:?}", path.display(), i + 1),
        }
    }
    Ok(rows)
}

/// Read a TOML config file as `T` and check it with `validate`, naming the file on error
/// (`what` names the kind in a parse error: "invalid PPO config").
pub fn load_config<T: serde::de::DeserializeOwned>(path: &Path, what: &str, validate: impl Fn(&T) -> Result<()>) -> Result<T> {
    let cfg: T = read_config(path, what)?;
    validate(&cfg).with_context(|| format!("{}", path.display()))?;
    Ok(cfg)
}

/// [`load_config`] without the validation, for a caller that completes the config first (a
/// command's flags) and validates it then.
pub fn read_config<T: serde::de::DeserializeOwned>(path: &Path, what: &str) -> Result<T> {
    let text = read_to_string(path)?;
    toml::from_str(&text).with_context(|| format!("{}: invalid {what}", path.display()))
}

/// [`apply_overrides`], then `validate` on the result (every learner's `with_overrides`).
pub fn apply_overrides_checked<T: serde::Serialize + serde::de::DeserializeOwned>(
    cfg: &T,
    sets: &[String],
    validate: impl Fn(&T) -> Result<()>,
) -> Result<T> {
    let cfg = apply_overrides(cfg, sets)?;
    validate(&cfg)?;
    Ok(cfg)
}

/// Apply `key.path=value` overrides to any config (TOML values; bare words are strings);
/// an unknown key or a value of the wrong kind is an error naming the override.
pub fn apply_overrides<T: serde::Serialize + serde::de::DeserializeOwned>(cfg: &T, sets: &[String]) -> Result<T> {
    let mut v = toml::Value::try_from(cfg)?;
    for s in sets {
        let (key, val) = s.split_once('=').with_context(|| format!("override {s:?} is not key=value"))?;
        let parsed: toml::Value = toml::from_str::<toml::Table>(&format!("x = {val}"))
            .map(|mut t| t.remove("x").expect("x"))
            .unwrap_or_else(|_| toml::Value::String(val.to_string()));
        let mut cur = &mut v;
        let parts: Vec<&str> = key.split('.').collect();
        for (i, p) in parts.iter().enumerate() {
            let table = cur
                .as_table_mut()
                .with_context(|| format!("override {key:?}: {p:?} is not a table"))?;
            if i + 1 == parts.len() {
                let known = table.contains_key(*p);
                table.insert(p.to_string(), parsed.clone());
                // An unset optional field is absent from the serialized config: the config's
                // own parser (unknown fields denied) tells it from a misspelt one.
                // An override the config's parser refuses is named, whichever field it broke.
                if let Err(e) = v.clone().try_into::<T>() {
                    if known {
                        anyhow::bail!("override {s:?}: {e}");
                    }
                    anyhow::bail!("override {key:?}: unknown setting {p:?} ({e})");
                }
                break;
            }
            cur = table
                .get_mut(*p)
                .with_context(|| format!("override {key:?}: unknown section {p:?}"))?;
        }
    }
    v.try_into().with_context(|| "overrides give an invalid config")
}

fn machine_cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get()).max(1)
}

thread_local! {
    static CORES_HERE: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
}

/// The cores the work on this thread may use: inside a [`per_core`] job its share of the
/// machine, elsewhere the machine's cores.
pub fn cores_here() -> usize {
    match CORES_HERE.get() {
        0 => machine_cores(),
        n => n,
    }
}

/// Run `job` on every item, at most one per core at a time (independent agents: one thread
/// each, candle single-threaded inside), returning the results in item order; the first error
/// (or a panicked thread) is returned after its batch finishes. Each job's [`cores_here`] is
/// the machine's cores over the jobs running at once (a DQN agent's `dqn.update_threads = 0`
/// reads it).
pub fn per_core<T: Sync, R: Send>(items: &[T], job: impl Fn(&T) -> Result<R> + Sync) -> Result<Vec<R>> {
    let cores = machine_cores();
    let mut results = Vec::with_capacity(items.len());
    for chunk in items.chunks(cores) {
        let share = (cores / chunk.len()).max(1);
        let outs: Vec<Result<R>> = std::thread::scope(|s| {
            let handles: Vec<_> = chunk
                .iter()
                .map(|item| {
                    s.spawn(|| {
                        CORES_HERE.set(share);
                        job(item)
                    })
                })
                .collect();
            handles
                .into_iter()
                .map(|h| h.join().unwrap_or_else(|_| Err(anyhow::anyhow!("worker thread panicked"))))
                .collect()
        });
        for r in outs {
            results.push(r?);
        }
    }
    Ok(results)
}

/// A setting's check: `Ok` when `ok`, else an error naming the field, its value and what it
/// must be (`must` reads after "must be", e.g. "in [0, 1]").
pub fn ensure_setting(field: &str, value: impl std::fmt::Display, must: &str, ok: bool) -> Result<()> {
    if ok {
        return Ok(());
    }
    anyhow::bail!("{field} = {value}: must be {must}")
}

/// Checks of a finite `f64` setting in a closed range.
pub fn ensure_in(field: &str, v: f64, lo: f64, hi: f64) -> Result<()> {
    ensure_setting(field, v, &format!("in [{lo}, {hi}]"), v.is_finite() && (lo..=hi).contains(&v))
}

/// A finite `f64` setting of at least `lo`.
pub fn ensure_at_least(field: &str, v: f64, lo: f64) -> Result<()> {
    ensure_setting(field, v, &format!("a finite number >= {lo}"), v.is_finite() && v >= lo)
}

/// An action repeat given in place of an agent's `own` (`field` names it in the error), else
/// `own`. Range: >= 1.
pub fn repeat_or(field: &str, given: Option<usize>, own: usize) -> Result<usize> {
    let n = given.unwrap_or(own);
    ensure_setting(field, n, ">= 1", n >= 1)?;
    Ok(n)
}

/// A finite `f64` setting above 0.
pub fn ensure_positive(field: &str, v: f64) -> Result<()> {
    ensure_setting(field, v, "a finite number > 0", v.is_finite() && v > 0.0)
}

/// An integer setting of at least `lo`.
pub fn ensure_min(field: &str, v: u64, lo: u64) -> Result<()> {
    ensure_setting(field, v, &format!("at least {lo}"), v >= lo)
}

/// Hidden layer widths: each at least 1 and at most 4096.
pub fn ensure_widths(field: &str, widths: &[usize]) -> Result<()> {
    ensure_setting(
        field,
        format!("{widths:?}"),
        "widths from 1 to 4096",
        widths.iter().all(|&w| (1..=4096).contains(&w)),
    )
}

/// Index of the largest value (the first of equals); NaN never wins.
pub fn argmax(v: &[f32]) -> usize {
    let mut best = 0;
    for (i, &x) in v.iter().enumerate() {
        if x > v[best] || v[best].is_nan() {
            best = i;
        }
    }
    best
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_per_core_job_gets_its_share_of_the_cores() {
        let cores = super::machine_cores();
        assert_eq!(super::cores_here(), cores);
        let jobs: Vec<usize> = (0..cores.min(2)).collect();
        let seen = super::per_core(&jobs, |_| Ok(super::cores_here())).unwrap();
        assert!(seen.iter().all(|&c| c == (cores / jobs.len()).max(1)), "{seen:?} of {cores} cores");
    }
}
