//! A sweep's rows file (`--rows FILE`): every finished row is appended as one CSV line
//! the moment its run completes, so a killed sweep keeps what it did and `--resume`
//! runs only the items not yet written.
//!
//! Format (text, one record a line):
//!
//! ```text
//! # bench-sweep-rows v2 shard=I/N items=T grid={…the grid as JSON…}
//! item,current_U0,…,rudder_reversals,final_heading_err_deg,thrust_total_variation,thrust_at_limit_share
//! 0,0.9,0,0,4,1,pid,…
//! ```
//!
//! `item` is the row's index in the grid's item order ([`super::Grid::items`]); the
//! columns after it are those of [`super::csv`] plus the rest of
//! [`crate::metrics::Quality`], so a row read back equals the row written (numbers are
//! written in Rust's shortest round-trip form and parsed back exactly). Each line goes to
//! the file in one `write` call on a file opened for appending; a line cut by a kill is
//! dropped (and the file truncated to its last complete line) on `--resume`.

use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use super::shard::Shard;
use super::{csv_fields, Case, Grid, Row, CSV_HEADER};
use crate::keepers::Kind;
use crate::metrics::Quality;

/// The first word of a rows file. v2: the controller `exact` has the observer's
/// information only and `oracle` is what v1 called `exact` (true environment).
const MAGIC: &str = "# bench-sweep-rows v2";

/// The first word of a v1 rows file, refused: its `exact` rows are today's `oracle`.
const MAGIC_V1: &str = "# bench-sweep-rows v1";

/// Columns after [`CSV_HEADER`]'s.
const EXTRA_HEADER: &str = "final_heading_err_deg,thrust_total_variation,thrust_at_limit_share";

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
    /// `--resume` on a file of another grid or shard.
    #[error("{path}: written by another sweep ({found}); this one is {expected}: give another --rows file or the same grid and --shard")]
    Mismatch {
        /// The file.
        path: String,
        /// Its header.
        found: String,
        /// This sweep's header.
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
    /// Items in the whole grid.
    pub items: usize,
    /// The grid, as the JSON text written (compared as text between files).
    pub grid_json: String,
}

impl Header {
    /// The header of `grid`'s shard `shard`.
    pub fn of(grid: &Grid, shard: Shard) -> Self {
        Self {
            shard,
            items: grid.items().len(),
            // A grid of numbers, lists and enums always serialises.
            grid_json: serde_json::to_string(grid).unwrap_or_default(),
        }
    }

    fn line(&self) -> String {
        format!(
            "{MAGIC} shard={} items={} grid={}\n",
            self.shard, self.items, self.grid_json
        )
    }

    /// The grid it names.
    pub fn grid(&self) -> Result<Grid, String> {
        serde_json::from_str(&self.grid_json).map_err(|e| e.to_string())
    }

    fn parse(text: &str) -> Result<Self, String> {
        if text.starts_with(MAGIC_V1) {
            return Err(
                "a rows file of version v1, this build reads v2 only (v1's `exact` \
                 controller is today's `oracle`; v2's `exact` has the observer's \
                 information only): run the sweep again"
                    .to_string(),
            );
        }
        let rest = text
            .strip_prefix(MAGIC)
            .ok_or_else(|| format!("not a bench sweep rows file (expected {MAGIC:?})"))?;
        let rest = rest.trim_start();
        let (shard, rest) = rest
            .strip_prefix("shard=")
            .and_then(|r| r.split_once(' '))
            .ok_or("no shard=I/N")?;
        let shard = Shard::parse(shard, &|_| None).map_err(|e| e.to_string())?;
        let (items, grid) = rest
            .strip_prefix("items=")
            .and_then(|r| r.split_once(' '))
            .ok_or("no items=T")?;
        let items = items.parse().map_err(|_| format!("items={items:?}"))?;
        let grid_json = grid.strip_prefix("grid=").ok_or("no grid=")?.to_string();
        Ok(Self {
            shard,
            items,
            grid_json,
        })
    }
}

fn column_line() -> String {
    format!("item,{},{EXTRA_HEADER}\n", CSV_HEADER.trim_end())
}

/// A rows file open for appending; shared by the worker threads.
#[derive(Debug)]
pub struct Journal {
    file: Mutex<File>,
    path: PathBuf,
}

impl Journal {
    /// A new file (an existing one is replaced) with `header`.
    pub fn create(path: &Path, header: &Header) -> Result<Self, JournalError> {
        let mut f = File::create(path).map_err(io(path))?;
        f.write_all((header.line() + &column_line()).as_bytes())
            .map_err(io(path))?;
        Ok(Self {
            file: Mutex::new(f),
            path: path.to_path_buf(),
        })
    }

    /// Opens `path` to continue it: its rows (in file order) are returned and new rows
    /// are appended after them. A missing or empty file is created. A last line without
    /// its newline (cut by a kill) is dropped from the file. A file of another grid or
    /// shard is refused.
    pub fn resume(path: &Path, header: &Header) -> Result<(Self, Vec<(usize, Row)>), JournalError> {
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
        let (found, rows) = parse(path, &text[..complete])?;
        if found.grid_json != header.grid_json || found.shard != header.shard {
            return Err(JournalError::Mismatch {
                path: path.display().to_string(),
                found: format!("shard {} of grid {}", found.shard, found.grid_json),
                expected: format!("shard {} of grid {}", header.shard, header.grid_json),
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
        Ok((
            Self {
                file: Mutex::new(f),
                path: path.to_path_buf(),
            },
            rows,
        ))
    }

    /// Appends one row (one `write` of the whole line).
    pub fn append(&self, item: usize, row: &Row) -> Result<(), JournalError> {
        let q = &row.quality;
        let line = format!(
            "{item},{},{},{},{}\n",
            csv_fields(row),
            q.final_heading_err_deg,
            q.thrust_total_variation,
            q.thrust_at_limit_share
        );
        // A poisoned lock only means another writer panicked; the file is still whole
        // lines, so keep writing.
        let mut f = self.file.lock().unwrap_or_else(|p| p.into_inner());
        f.write_all(line.as_bytes()).map_err(io(&self.path))
    }
}

/// Reads a rows file: its header and its rows in file order. A last line without its
/// newline is ignored (a run killed while writing it).
pub fn read(path: &Path) -> Result<(Header, Vec<(usize, Row)>), JournalError> {
    let text = std::fs::read_to_string(path).map_err(io(path))?;
    let complete = text.rfind('\n').map_or(0, |i| i + 1);
    parse(path, &text[..complete])
}

fn parse(path: &Path, text: &str) -> Result<(Header, Vec<(usize, Row)>), JournalError> {
    let bad = |line: usize, reason: String| JournalError::Format {
        path: path.display().to_string(),
        line,
        reason,
    };
    let mut lines = text.lines();
    let header = Header::parse(lines.next().unwrap_or_default()).map_err(|r| bad(1, r))?;
    match lines.next() {
        Some(l) if l.starts_with("item,") => {}
        _ => return Err(bad(2, "no column line (item,current_U0,…)".into())),
    }
    let mut rows = Vec::new();
    for (i, l) in lines.enumerate() {
        let n = i + 3;
        let (item, row) = parse_row(l).map_err(|r| bad(n, r))?;
        if item >= header.items {
            return Err(bad(
                n,
                format!("item {item} beyond the grid's {}", header.items),
            ));
        }
        rows.push((item, row));
    }
    Ok((header, rows))
}

fn parse_row(line: &str) -> Result<(usize, Row), String> {
    let f: Vec<&str> = line.split(',').collect();
    if f.len() != 18 {
        return Err(format!("{} fields, expected 18", f.len()));
    }
    let num = |i: usize| -> Result<f64, String> {
        f[i].parse::<f64>()
            .map_err(|_| format!("field {} = {:?} is not a number", i + 1, f[i]))
    };
    let int = |i: usize| -> Result<u64, String> {
        f[i].parse::<u64>()
            .map_err(|_| format!("field {} = {:?} is not a whole number", i + 1, f[i]))
    };
    let controller = match f[6] {
        "arma" => Kind::Arma,
        "exact" => Kind::Exact,
        "oracle" => Kind::Oracle,
        "pid" => Kind::Pid,
        other => return Err(format!("controller {other:?}")),
    };
    let settling_time = if f[10].is_empty() {
        None
    } else {
        Some(num(10)?)
    };
    let row = Row {
        case: Case {
            current: num(1)?,
            direction_deg: num(2)?,
            start: [num(3)?, num(4)?],
            seed: int(5)?,
        },
        controller,
        quality: Quality {
            hold_rms_pos_err_l: num(7)?,
            hold_max_pos_err_l: num(8)?,
            hold_max_heading_err_deg: num(9)?,
            settling_time,
            mean_pose_error_e: num(11)?,
            final_pos_err_l: num(12)?,
            max_abs_rudder_deg: num(13)?,
            rudder_reversals: u32::try_from(int(14)?).map_err(|e| e.to_string())?,
            final_heading_err_deg: num(15)?,
            thrust_total_variation: num(16)?,
            thrust_at_limit_share: num(17)?,
        },
    };
    Ok((int(0)? as usize, row))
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
    /// Files of different grids.
    #[error("{a} and {b} are rows of different grids")]
    Grids {
        /// One file.
        a: String,
        /// Another.
        b: String,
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

/// Merges shards' rows files into the grid's rows in item order (the unsharded table),
/// with the grid they came from. Every item must be in exactly one file.
pub fn merge(paths: &[PathBuf]) -> Result<(Grid, Vec<Row>), MergeError> {
    let first = paths.first().ok_or(MergeError::Empty)?;
    let mut header: Option<Header> = None;
    let mut slots: Vec<Option<(Row, usize)>> = Vec::new();
    for (k, p) in paths.iter().enumerate() {
        let (h, rows) = read(p)?;
        match &header {
            None => {
                slots = vec![None; h.items];
                header = Some(h);
            }
            Some(h0) if h0.grid_json != h.grid_json || h0.items != h.items => {
                return Err(MergeError::Grids {
                    a: first.display().to_string(),
                    b: p.display().to_string(),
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
    let grid = header.grid().map_err(|reason| JournalError::Format {
        path: first.display().to_string(),
        line: 1,
        reason,
    })?;
    Ok((grid, slots.into_iter().flatten().map(|(r, _)| r).collect()))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Catches a v1 rows file (written when `exact` was today's `oracle`) being read
    /// as v2 — its `exact` rows would silently stand for the other controller — or
    /// refused without saying why: the header parse fails naming both versions and
    /// `oracle`, and a v2 header of the same shape parses.
    #[test]
    fn a_v1_rows_file_is_refused_naming_both_versions() {
        let rest = " shard=1/1 items=2 grid={}";
        let e = Header::parse(&format!("{MAGIC_V1}{rest}")).unwrap_err();
        assert!(
            e.contains("v1") && e.contains("v2") && e.contains("oracle"),
            "{e}"
        );
        let h = Header::parse(&format!("{MAGIC}{rest}")).unwrap();
        assert_eq!((h.items, h.grid_json.as_str()), (2, "{}"));
    }
}
