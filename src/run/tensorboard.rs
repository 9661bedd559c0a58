//! TensorBoard event files: every training run writes `events.out.tfevents.musclepat` beside
//! `train.csv`, the same scalars under CleanRL's tags, so that `tensorboard --logdir runs`
//! shows musclepat runs beside SB3's and CleanRL's.
//!
//! The file is a view of the CSV logs: each `train.csv` row becomes one scalar per column at
//! its `step`, each `validation.csv` row one per column under `eval/`. A resumed run rewrites
//! the file from the rows it kept (so no step appears twice), then appends. Every record goes
//! straight to the file (no buffer), so a SIGKILL loses at most the record being written.

use crate::util::read_to_string;
use anyhow::{Context, Result};
use std::fs::File;
use std::path::{Path, PathBuf};
use syntaxdot_summary::SummaryWriter;

/// The event file's name inside a run folder (TensorBoard reads any name holding `tfevents`).
pub const EVENT_FILE: &str = "events.out.tfevents.musclepat";

/// The TensorBoard tag of a `train.csv` column: CleanRL's names where it has one, else
/// `charts/<column>`. `step` is the x axis, not a scalar (None).
pub fn train_tag(column: &str) -> Option<String> {
    Some(match column {
        "step" => return None,
        "return" => "charts/episodic_return".into(),
        "length" => "charts/episodic_length".into(),
        "sps" => "charts/SPS".into(),
        "qf_loss" | "actor_loss" => format!("losses/{column}"),
        other => format!("charts/{other}"),
    })
}

/// The tag of an `updates.csv` column (PPO): CleanRL's `losses/*` and `charts/learning_rate`.
pub fn update_tag(column: &str) -> Option<String> {
    Some(match column {
        "step" | "update" => return None,
        "learning_rate" => "charts/learning_rate".into(),
        other => format!("losses/{other}"),
    })
}

/// The tag of a `validation.csv` column: `eval/<column>` (`eval/mean_distance`, `eval/falls`).
pub fn eval_tag(column: &str) -> Option<String> {
    (column != "step").then(|| format!("eval/{column}"))
}

/// The event file of one run folder (or nothing, when TensorBoard logging is off).
pub struct EventLog {
    writer: Option<SummaryWriter<File>>,
    path: PathBuf,
}

impl EventLog {
    /// No file: every call does nothing.
    pub fn off() -> Self {
        EventLog {
            writer: None,
            path: PathBuf::new(),
        }
    }

    /// The event file of run folder `dir`, started over from the CSV logs there: the rows of
    /// `train.csv` (with its header) and those of `validation.csv` up to agent step `step`
    /// (a resumed run's checkpoint; a new run passes its fresh `train.csv` and step 0). The
    /// rewrite replaces the old file in one rename.
    pub fn create(dir: &Path, train_csv: &str, step: u64) -> Result<Self> {
        let path = dir.join(EVENT_FILE);
        let tmp = dir.join(format!(".{EVENT_FILE}.tmp{}", std::process::id()));
        let file = File::create(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
        let writer = SummaryWriter::new(file).with_context(|| format!("writing {}", tmp.display()))?;
        let mut log = EventLog {
            writer: Some(writer),
            path: tmp.clone(),
        };
        let validation = dir.join("validation.csv");
        let validation = if validation.exists() {
            read_to_string(&validation)?
        } else {
            String::new()
        };
        let step_of = |row: &str| row.split(',').next().and_then(|s| s.parse::<u64>().ok());
        let updates = dir.join("updates.csv");
        let updates = if updates.exists() {
            read_to_string(&updates)?
        } else {
            String::new()
        };
        let (mut train, mut eval, mut upd) = (train_csv.lines(), validation.lines(), updates.lines());
        let headers = [train.next().unwrap_or(""), upd.next().unwrap_or(""), eval.next().unwrap_or("")];
        // In the order the run wrote them: at one step, its episodes, then the update (PPO),
        // then the validation; the sort is stable, so rows of one kind keep their order.
        let mut rows: Vec<(u64, usize, &str)> = train.map(|r| (step_of(r).unwrap_or(0), 0, r)).collect();
        for (kind, lines) in [(1, upd), (2, eval)] {
            rows.extend(lines.filter_map(|r| step_of(r).filter(|&s| s <= step).map(|s| (s, kind, r))));
        }
        rows.sort_by_key(|&(s, kind, _)| (s, kind));
        for (_, kind, row) in rows {
            match kind {
                0 => log.train_row(headers[0], row)?,
                1 => log.update_row(headers[1], row)?,
                _ => log.eval_row(headers[2], row)?,
            }
        }
        std::fs::rename(&tmp, &path).with_context(|| format!("renaming {} -> {}", tmp.display(), path.display()))?;
        log.path = path;
        Ok(log)
    }

    /// One `train.csv` row (its columns named by `header`).
    pub fn train_row(&mut self, header: &str, row: &str) -> Result<()> {
        self.write_row(header, row, train_tag)
    }

    /// One `updates.csv` row (PPO; its columns named by `header`).
    pub fn update_row(&mut self, header: &str, row: &str) -> Result<()> {
        self.write_row(header, row, update_tag)
    }

    /// One `validation.csv` row (its columns named by `header`).
    pub fn eval_row(&mut self, header: &str, row: &str) -> Result<()> {
        self.write_row(header, row, eval_tag)
    }

    /// Each finite field of `row` as a scalar at the row's `step`, under `tag(column)`.
    fn write_row(&mut self, header: &str, row: &str, tag: fn(&str) -> Option<String>) -> Result<()> {
        let Some(writer) = self.writer.as_mut() else { return Ok(()) };
        let fields: Vec<(&str, &str)> = header.split(',').zip(row.split(',')).collect();
        let step = fields
            .iter()
            .find(|(c, _)| *c == "step")
            .and_then(|(_, v)| v.parse::<i64>().ok())
            .with_context(|| format!("{}: a row without a step: {row}", self.path.display()))?;
        for (column, value) in fields {
            // Empty fields (no distance off the runner) and NaN (no loss before learning) are gaps.
            let (Some(tag), Ok(value)) = (tag(column), value.parse::<f32>()) else {
                continue;
            };
            if !value.is_finite() {
                continue;
            }
            writer
                .write_scalar(tag, step, value)
                .with_context(|| format!("writing {}", self.path.display()))?;
        }
        Ok(())
    }
}

/// One scalar read back from an event file.
#[derive(Debug, Clone, PartialEq)]
pub struct Scalar {
    /// Its tag (`charts/episodic_return`).
    pub tag: String,
    /// The agent step it was logged at.
    pub step: i64,
    /// Its value.
    pub value: f32,
    /// When it was written (seconds since the Unix epoch).
    pub wall_time: f64,
}

/// Every scalar of event file `path`, in file order (for tests and tools; TensorBoard itself
/// reads the file with its own reader). A truncated last record (a write cut by a kill) ends
/// the list; a bad checksum anywhere else is an error.
pub fn read_scalars(path: &Path) -> Result<Vec<Scalar>> {
    use prost::Message;
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    let mut out = Vec::new();
    let mut at = 0usize;
    while at + 12 <= bytes.len() {
        let len = u64::from_le_bytes(bytes[at..at + 8].try_into()?) as usize;
        let (start, end) = (at + 12, at + 12 + len);
        if end + 4 > bytes.len() {
            break;
        }
        let data = &bytes[start..end];
        let crc = u32::from_le_bytes(bytes[end..end + 4].try_into()?);
        if crc != masked_crc32c(data) {
            anyhow::bail!("{}: bad checksum in the record at byte {at}", path.display());
        }
        let event = proto::Event::decode(data).with_context(|| format!("{}: bad record at byte {at}", path.display()))?;
        if let Some(summary) = event.summary {
            for v in summary.value {
                if let Some(value) = v.simple_value {
                    out.push(Scalar {
                        tag: v.tag,
                        step: event.step,
                        value,
                        wall_time: event.wall_time,
                    });
                }
            }
        }
        at = end + 4;
    }
    Ok(out)
}

/// TFRecord's checksum: CRC-32C, rotated and offset.
fn masked_crc32c(data: &[u8]) -> u32 {
    let mut crc = !0u32;
    for &b in data {
        crc ^= u32::from(b);
        for _ in 0..8 {
            crc = if crc & 1 == 1 { (crc >> 1) ^ 0x82f6_3b78 } else { crc >> 1 };
        }
    }
    let crc = !crc;
    crc.rotate_right(15).wrapping_add(0xa282_ead8)
}

/// The parts of TensorFlow's `Event` and `Summary` messages a scalar reader needs.
mod proto {
    #[derive(Clone, PartialEq, prost::Message)]
    pub struct Event {
        #[prost(double, tag = "1")]
        pub wall_time: f64,
        #[prost(int64, tag = "2")]
        pub step: i64,
        #[prost(message, optional, tag = "5")]
        pub summary: Option<Summary>,
    }

    #[derive(Clone, PartialEq, prost::Message)]
    pub struct Summary {
        #[prost(message, repeated, tag = "1")]
        pub value: Vec<Value>,
    }

    #[derive(Clone, PartialEq, prost::Message)]
    pub struct Value {
        #[prost(string, tag = "1")]
        pub tag: String,
        #[prost(float, optional, tag = "2")]
        pub simple_value: Option<f32>,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_become_scalars_under_cleanrl_tags_and_a_rewrite_keeps_only_the_given_rows() {
        let dir = tempfile::tempdir().unwrap();
        let header = "step,episode,return,length,distance,sps,qf_loss";
        let csv = format!("{header}\n200,1,-3.5,200,,812.0,0.25\n");
        std::fs::write(dir.path().join("validation.csv"), "step,mean_return,falls\n100,1.5,2\n300,2.5,1\n").unwrap();
        let mut log = EventLog::create(dir.path(), &csv, 200).unwrap();
        log.train_row(header, "400,2,-1.25,200,,790.5,0.125").unwrap();
        let got = read_scalars(&dir.path().join(EVENT_FILE)).unwrap();
        let tags: Vec<(&str, i64, f32)> = got.iter().map(|s| (s.tag.as_str(), s.step, s.value)).collect();
        assert_eq!(
            tags,
            vec![
                // In step order; the validation row after the checkpoint (step 300) is left out.
                ("eval/mean_return", 100, 1.5),
                ("eval/falls", 100, 2.0),
                ("charts/episode", 200, 1.0),
                ("charts/episodic_return", 200, -3.5),
                ("charts/episodic_length", 200, 200.0),
                ("charts/SPS", 200, 812.0),
                ("losses/qf_loss", 200, 0.25),
                ("charts/episode", 400, 2.0),
                ("charts/episodic_return", 400, -1.25),
                ("charts/episodic_length", 400, 200.0),
                ("charts/SPS", 400, 790.5),
                ("losses/qf_loss", 400, 0.125),
            ]
        );
        // Nothing hidden is left behind.
        let names: Vec<String> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into())
            .collect();
        assert!(names.iter().all(|n| !n.starts_with('.')), "{names:?}");
    }

    #[test]
    fn a_record_cut_by_a_kill_ends_the_read_and_a_flipped_byte_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let mut log = EventLog::create(dir.path(), "step,return\n1,2\n", 0).unwrap();
        log.train_row("step,return", "2,3").unwrap();
        let path = dir.path().join(EVENT_FILE);
        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() - 3]).unwrap();
        assert_eq!(read_scalars(&path).unwrap().len(), 1);
        let mut bad = bytes.clone();
        let n = bad.len();
        bad[n - 6] ^= 1;
        std::fs::write(&path, &bad).unwrap();
        let err = read_scalars(&path).unwrap_err().to_string();
        assert!(err.contains("bad checksum") && err.contains(EVENT_FILE), "{err}");
    }
}
