//! A rows file (`--rows FILE`) of a sharded job: every finished record is appended as
//! one CSV line the moment it completes, so a killed job keeps what it did and
//! `--resume` runs only the items not yet written. `bench sweep` writes [`super::Row`]s,
//! `bench capability` its bisections ([`crate::capability::Entry`]); both through the
//! [`Record`] trait.
//!
//! Format (text, one record a line), for the sweep:
//!
//! ```text
//! # bench-sweep-rows v1 shard=I/N items=T grid={…the grid as JSON…}
//! item,current_U0,…,rudder_reversals,final_heading_err_deg,thrust_total_variation,thrust_at_limit_share
//! 0,0.9,0,0,4,1,pid,…
//! ```
//!
//! `item` is the record's index in the job's item order ([`super::Grid::items`] for a
//! sweep); the sweep's columns after it are those of [`super::csv`] plus the rest of
//! [`crate::metrics::Quality`], so a row read back equals the row written (numbers are
//! written in Rust's shortest round-trip form and parsed back exactly). Each line goes to
//! the file in one `write` call on a file opened for appending; a line cut by a kill is
//! dropped (and the file truncated to its last complete line) on `--resume`.

use std::fs::{File, OpenOptions};
use std::io::Write;
use std::marker::PhantomData;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use super::shard::Shard;
use super::{csv_fields, Case, Grid, Row, CSV_HEADER};
use crate::keepers::Kind;
use crate::metrics::Quality;

/// What a rows file holds: one record per line after `item,`.
pub trait Record: Sized {
    /// The first words of the file (`# bench-sweep-rows v2`).
    const MAGIC: &'static str;
    /// The header's key for the job's description (`grid`, `spec`).
    const SPEC: &'static str;
    /// The column names after `item,` (no newline).
    fn columns() -> String;
    /// The record's fields after `item,` (no newline; shortest round-trip numbers).
    fn fields(&self) -> String;
    /// The record of the fields after `item,` (the inverse of [`Record::fields`]).
    fn parse(fields: &[&str]) -> Result<Self, String>;
    /// Why a file that starts with `text` is refused although it is of this command
    /// (an older version whose records mean something else), if it is.
    fn refused(_text: &str) -> Option<String> {
        None
    }
}

/// Columns after [`CSV_HEADER`]'s.
const EXTRA_HEADER: &str = "final_heading_err_deg,thrust_total_variation,thrust_at_limit_share";

/// The first words of a v1 sweep rows file, refused: its `exact` rows are today's
/// `oracle` (true environment), and v2's `exact` has the observer's information only.
const SWEEP_MAGIC_V1: &str = "# bench-sweep-rows v1";

impl Record for Row {
    /// v2: the controller `exact` has the observer's information only and `oracle` is
    /// what v1 called `exact`.
    const MAGIC: &'static str = "# bench-sweep-rows v2";
    const SPEC: &'static str = "grid";

    fn refused(text: &str) -> Option<String> {
        text.starts_with(SWEEP_MAGIC_V1).then(|| {
            "a rows file of version v1, this build reads v2 only (v1's `exact` controller \
             is today's `oracle`; v2's `exact` has the observer's information only): run \
             the sweep again"
                .to_string()
        })
    }

    fn columns() -> String {
        format!("{},{EXTRA_HEADER}", CSV_HEADER.trim_end())
    }

    fn fields(&self) -> String {
        let q = &self.quality;
        format!(
            "{},{},{},{}",
            csv_fields(self),
            q.final_heading_err_deg,
            q.thrust_total_variation,
            q.thrust_at_limit_share
        )
    }

    fn parse(f: &[&str]) -> Result<Self, String> {
        if f.len() != 17 {
            return Err(format!("{} fields, expected 18", f.len() + 1));
        }
        let num = |i: usize| -> Result<f64, String> {
            f[i].parse::<f64>()
                .map_err(|_| format!("field {} = {:?} is not a number", i + 2, f[i]))
        };
        let int = |i: usize| -> Result<u64, String> {
            f[i].parse::<u64>()
                .map_err(|_| format!("field {} = {:?} is not a whole number", i + 2, f[i]))
        };
        let settling_time = if f[9].is_empty() { None } else { Some(num(9)?) };
        Ok(Row {
            case: Case {
                current: num(0)?,
                direction_deg: num(1)?,
                start: [num(2)?, num(3)?],
                seed: int(4)?,
            },
            controller: parse_kind(f[5])?,
            quality: Quality {
                hold_rms_pos_err_l: num(6)?,
                hold_max_pos_err_l: num(7)?,
                hold_max_heading_err_deg: num(8)?,
                settling_time,
                mean_pose_error_e: num(10)?,
                final_pos_err_l: num(11)?,
                max_abs_rudder_deg: num(12)?,
                rudder_reversals: u32::try_from(int(13)?).map_err(|e| e.to_string())?,
                final_heading_err_deg: num(14)?,
                thrust_total_variation: num(15)?,
                thrust_at_limit_share: num(16)?,
            },
        })
    }
}

/// A controller's name as written by [`super::kind_name`], read back.
pub fn parse_kind(name: &str) -> Result<Kind, String> {
    <Kind as clap::ValueEnum>::value_variants()
        .iter()
        .copied()
        .find(|&k| super::kind_name(k) == name)
        .ok_or_else(|| format!("controller {name:?}"))
}

/// Why a rows file could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum JournalError {
    /// The file system refused.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// What went wrong.
        source: std::io::Error,
    },
    /// Not a rows file, or a line that cannot be read.
    #[error("{path} line {line}: {reason}")]
    Format {
        /// The file.
        path: String,
        /// Line number (1-based).
        line: usize,
        /// What is wrong.
        reason: String,
    },
    /// `--resume` on a file of another job or shard.
    #[error("{path}: written by another run ({found}); this one is {expected}: give another --rows file or the same arguments and --shard")]
    Mismatch {
        /// The file.
        path: String,
        /// Its header.
        found: String,
        /// This run's header.
        expected: String,
    },
}

fn io(path: &Path) -> impl Fn(std::io::Error) -> JournalError + '_ {
    move |source| JournalError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// What a rows file's first line says.
#[derive(Debug, Clone, PartialEq)]
pub struct Header {
    /// The shard that wrote it.
    pub shard: Shard,
    /// Items in the whole job.
    pub items: usize,
    /// The job (a sweep's grid, a capability analysis's spec) as the JSON text written
    /// (compared as text between files).
    pub spec_json: String,
}

impl Header {
    /// The header of `grid`'s shard `shard`, run with `settings` (see [`with_settings`]).
    pub fn of(grid: &Grid, settings: &serde_json::Value, shard: Shard) -> Self {
        Self {
            shard,
            items: grid.items().len(),
            // A grid of numbers, lists and enums always serialises.
            spec_json: with_settings(serde_json::to_value(grid).unwrap_or_default(), settings),
        }
    }

    /// The sweep grid it names.
    pub fn grid(&self) -> Result<Grid, String> {
        serde_json::from_value(self.spec()?).map_err(|e| e.to_string())
    }

    /// The job's spec without its `settings` (the grid, or a capability's spec).
    pub fn spec(&self) -> Result<serde_json::Value, String> {
        let mut v: serde_json::Value =
            serde_json::from_str(&self.spec_json).map_err(|e| e.to_string())?;
        if let Some(o) = v.as_object_mut() {
            o.remove(SETTINGS_KEY);
        }
        Ok(v)
    }
}

/// The key of the run settings inside a rows file's spec.
pub const SETTINGS_KEY: &str = "settings";

/// The spec text of a rows file: the job's `spec` (an object) with the settings every
/// run shares beside it under [`SETTINGS_KEY`] — the rudder-move cost, the `exact`
/// integration, the PID gains ([`crate::sweep::Setup::describe`]) — so that `--resume`
/// and `merge` refuse files run with other settings as they refuse another grid.
pub fn with_settings(mut spec: serde_json::Value, settings: &serde_json::Value) -> String {
    if let Some(o) = spec.as_object_mut() {
        o.insert(SETTINGS_KEY.into(), settings.clone());
    }
    spec.to_string()
}

impl Header {
    fn line<R: Record>(&self) -> String {
        format!(
            "{} shard={} items={} {}={}\n",
            R::MAGIC,
            self.shard,
            self.items,
            R::SPEC,
            self.spec_json
        )
    }

    fn parse<R: Record>(text: &str) -> Result<Self, String> {
        if let Some(why) = R::refused(text) {
            return Err(why);
        }
        let rest = text
            .strip_prefix(R::MAGIC)
            .ok_or_else(|| format!("not a rows file of this command (expected {:?})", R::MAGIC))?;
        let rest = rest.trim_start();
        let (shard, rest) = rest
            .strip_prefix("shard=")
            .and_then(|r| r.split_once(' '))
            .ok_or("no shard=I/N")?;
        let shard = Shard::parse(shard, &|_| None).map_err(|e| e.to_string())?;
        let (items, spec) = rest
            .strip_prefix("items=")
            .and_then(|r| r.split_once(' '))
            .ok_or("no items=T")?;
        let items = items.parse().map_err(|_| format!("items={items:?}"))?;
        let spec_json = spec
            .strip_prefix(R::SPEC)
            .and_then(|r| r.strip_prefix('='))
            .ok_or_else(|| format!("no {}=", R::SPEC))?
            .to_string();
        Ok(Self {
            shard,
            items,
            spec_json,
        })
    }
}

fn column_line<R: Record>() -> String {
    format!("item,{}\n", R::columns())
}

/// A rows file open for appending; shared by the worker threads.
#[derive(Debug)]
pub struct Journal<R> {
    file: Mutex<File>,
    path: PathBuf,
    record: PhantomData<fn(&R)>,
}

impl<R: Record> Journal<R> {
    fn open(file: File, path: &Path) -> Self {
        Self {
            file: Mutex::new(file),
            path: path.to_path_buf(),
            record: PhantomData,
        }
    }

    /// A new file (an existing one is replaced) with `header`.
    pub fn create(path: &Path, header: &Header) -> Result<Self, JournalError> {
        let mut f = File::create(path).map_err(io(path))?;
        f.write_all((header.line::<R>() + &column_line::<R>()).as_bytes())
            .map_err(io(path))?;
        Ok(Self::open(f, path))
    }

    /// Opens `path` to continue it: its records (in file order) are returned and new
    /// ones are appended after them. A missing or empty file is created. A last line
    /// without its newline (cut by a kill) is dropped from the file. A file of another
    /// job or shard is refused.
    pub fn resume(path: &Path, header: &Header) -> Result<(Self, Vec<(usize, R)>), JournalError> {
        let text = match std::fs::read_to_string(path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => String::new(),
            Err(e) => return Err(io(path)(e)),
        };
        let complete = text.rfind('\n').map_or(0, |i| i + 1);
        // Empty, or killed before its two header lines were whole: no rows, start again.
        if text[..complete].lines().count() < 2 {
            return Ok((Self::create(path, header)?, Vec::new()));
        }
        let (found, rows) = parse::<R>(path, &text[..complete])?;
        if found.spec_json != header.spec_json || found.shard != header.shard {
            return Err(JournalError::Mismatch {
                path: path.display().to_string(),
                found: format!("shard {} of {} {}", found.shard, R::SPEC, found.spec_json),
                expected: format!("shard {} of {} {}", header.shard, R::SPEC, header.spec_json),
            });
        }
        let f = OpenOptions::new()
            .write(true)
            .open(path)
            .map_err(io(path))?;
        f.set_len(complete as u64).map_err(io(path))?;
        drop(f);
        let f = OpenOptions::new()
            .append(true)
            .open(path)
            .map_err(io(path))?;
        Ok((Self::open(f, path), rows))
    }

    /// Appends one record (one `write` of the whole line).
    pub fn append(&self, item: usize, record: &R) -> Result<(), JournalError> {
        let line = format!("{item},{}\n", record.fields());
        // A poisoned lock only means another writer panicked; the file is still whole
        // lines, so keep writing.
        let mut f = self.file.lock().unwrap_or_else(|p| p.into_inner());
        f.write_all(line.as_bytes()).map_err(io(&self.path))
    }
}

/// Reads a rows file: its header and its records in file order. A last line without its
/// newline is ignored (a run killed while writing it).
pub fn read<R: Record>(path: &Path) -> Result<(Header, Vec<(usize, R)>), JournalError> {
    let text = std::fs::read_to_string(path).map_err(io(path))?;
    let complete = text.rfind('\n').map_or(0, |i| i + 1);
    parse(path, &text[..complete])
}

fn parse<R: Record>(path: &Path, text: &str) -> Result<(Header, Vec<(usize, R)>), JournalError> {
    let bad = |line: usize, reason: String| JournalError::Format {
        path: path.display().to_string(),
        line,
        reason,
    };
    let mut lines = text.lines();
    let header = Header::parse::<R>(lines.next().unwrap_or_default()).map_err(|r| bad(1, r))?;
    match lines.next() {
        Some(l) if l.starts_with("item,") => {}
        _ => return Err(bad(2, format!("no column line (item,{})", R::columns()))),
    }
    let mut rows = Vec::new();
    for (i, l) in lines.enumerate() {
        let n = i + 3;
        let f: Vec<&str> = l.split(',').collect();
        let item: usize = f[0]
            .parse()
            .map_err(|_| bad(n, format!("item {:?} is not a whole number", f[0])))?;
        if item >= header.items {
            return Err(bad(
                n,
                format!("item {item} beyond the job's {}", header.items),
            ));
        }
        let record = R::parse(&f[1..]).map_err(|r| bad(n, r))?;
        rows.push((item, record));
    }
    Ok((header, rows))
}

/// Why shards' rows files do not make one table.
#[derive(Debug, thiserror::Error)]
pub enum MergeError {
    /// A file could not be read.
    #[error(transparent)]
    Journal(#[from] JournalError),
    /// No file given.
    #[error("no rows files given")]
    Empty,
    /// Files of different jobs (grids, specs).
    #[error("{a} and {b} are rows of different runs (another {spec} or command)")]
    Grids {
        /// One file.
        a: String,
        /// Another.
        b: String,
        /// What differs (`grid`, `spec`).
        spec: &'static str,
    },
    /// An item in two files (or twice in one).
    #[error("item {item} is in both {a} and {b} (the same shard given twice?)")]
    Duplicate {
        /// The item.
        item: usize,
        /// First file.
        a: String,
        /// Second file.
        b: String,
    },
    /// Items missing.
    #[error("{missing} of {items} items are in no file (first: item {first}); run the missing shards, or --resume the unfinished ones")]
    Missing {
        /// How many.
        missing: usize,
        /// Of how many.
        items: usize,
        /// The first one missing.
        first: usize,
    },
}

/// Merges shards' rows files into the job's records in item order (the unsharded
/// table), with the header of the first file (its shard aside, the same in every file).
/// Every item must be in exactly one file.
pub fn merge<R: Record>(paths: &[PathBuf]) -> Result<(Header, Vec<R>), MergeError> {
    let first = paths.first().ok_or(MergeError::Empty)?;
    let mut header: Option<Header> = None;
    let mut slots: Vec<Option<(R, usize)>> = Vec::new();
    for (k, p) in paths.iter().enumerate() {
        let (h, rows) = read::<R>(p)?;
        match &header {
            None => {
                slots = (0..h.items).map(|_| None).collect();
                header = Some(h);
            }
            Some(h0) if h0.spec_json != h.spec_json || h0.items != h.items => {
                return Err(MergeError::Grids {
                    a: first.display().to_string(),
                    b: p.display().to_string(),
                    spec: R::SPEC,
                })
            }
            Some(_) => {}
        }
        for (item, row) in rows {
            if let Some((_, j)) = &slots[item] {
                return Err(MergeError::Duplicate {
                    item,
                    a: paths[*j].display().to_string(),
                    b: p.display().to_string(),
                });
            }
            slots[item] = Some((row, k));
        }
    }
    let header = header.ok_or(MergeError::Empty)?;
    let missing: Vec<usize> = (0..slots.len()).filter(|&i| slots[i].is_none()).collect();
    if let Some(&first) = missing.first() {
        return Err(MergeError::Missing {
            missing: missing.len(),
            items: slots.len(),
            first,
        });
    }
    Ok((
        header,
        slots.into_iter().flatten().map(|(r, _)| r).collect(),
    ))
}

/// [`merge`] of a sweep's rows files, with the grid they came from.
pub fn merge_sweep(paths: &[PathBuf]) -> Result<(Grid, Vec<Row>), MergeError> {
    let (header, rows) = merge::<Row>(paths)?;
    let grid = header.grid().map_err(|reason| JournalError::Format {
        path: paths
            .first()
            .map_or(String::new(), |p| p.display().to_string()),
        line: 1,
        reason,
    })?;
    Ok((grid, rows))
}

#[cfg(test)]
mod version_tests {
    use super::*;

    /// Catches a v1 rows file (written when `exact` was today's `oracle`) being read
    /// as v2 — its `exact` rows would silently stand for the other controller — or
    /// refused without saying why: the header parse fails naming both versions and
    /// `oracle`, and a v2 header of the same shape parses.
    #[test]
    fn a_v1_rows_file_is_refused_naming_both_versions() {
        let rest = " shard=1/1 items=2 grid={}";
        let e = Header::parse::<Row>(&format!("{SWEEP_MAGIC_V1}{rest}")).unwrap_err();
        assert!(
            e.contains("v1") && e.contains("v2") && e.contains("oracle"),
            "{e}"
        );
        let h = Header::parse::<Row>(&format!("{}{rest}", Row::MAGIC)).unwrap();
        assert_eq!((h.items, h.spec_json.as_str()), (2, "{}"));
    }
}
