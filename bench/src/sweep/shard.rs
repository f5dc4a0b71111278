//! Splitting a sweep's work items over machines: shard `I/N` (I from 1 to N) runs the
//! items whose index in the grid's item order ([`super::Grid::items`]) is `I − 1` modulo
//! N. The partition depends only on the grid and N (never on the machine, the thread
//! count or timing), every item lies in exactly one shard, and round-robin spreads the
//! slow and fast items (controllers, currents) evenly.
//!
//! `auto` reads the index (and count) from a scheduler's environment: a Slurm job array
//! (`SLURM_ARRAY_TASK_ID` − `SLURM_ARRAY_TASK_MIN` + 1 of `SLURM_ARRAY_TASK_COUNT`), a
//! Kubernetes Indexed Job (`JOB_COMPLETION_INDEX`, 0-based, count given as `auto/N`) or
//! HyperQueue (`HQ_TASK_ID`, 0-based, count given as `auto/N`).

use std::fmt;

/// Why a `--shard` value was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ShardError {
    /// Not `I/N`, `auto` or `auto/N`.
    #[error("--shard {0:?}: expected I/N (1 <= I <= N), auto or auto/N")]
    Syntax(String),
    /// I or N out of range.
    #[error(
        "--shard {index}/{count}: the index must be in [1, {count}] and the count in [1, 1000000]"
    )]
    Range {
        /// The index given.
        index: u64,
        /// The count given.
        count: u64,
    },
    /// `auto` found no scheduler variable.
    #[error("--shard auto: none of SLURM_ARRAY_TASK_ID, JOB_COMPLETION_INDEX, HQ_TASK_ID is set")]
    NoScheduler,
    /// `auto` found the index but no count.
    #[error(
        "--shard auto: {var} is set but the shard count is not known: give it as --shard auto/N"
    )]
    NoCount {
        /// The variable that gave the index.
        var: &'static str,
    },
    /// A scheduler variable that is not a number.
    #[error("--shard auto: {var} = {value:?} is not a whole number")]
    BadVar {
        /// The variable.
        var: &'static str,
        /// Its value.
        value: String,
    },
    /// The count given disagrees with the scheduler's.
    #[error("--shard auto/{given}: SLURM_ARRAY_TASK_COUNT is {env}")]
    CountMismatch {
        /// Count on the command line.
        given: u64,
        /// Count in the environment.
        env: u64,
    },
}

/// Shard `index` of `count` (1-based index).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// 1..=count.
    pub index: u64,
    /// Number of shards.
    pub count: u64,
}

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl Shard {
    /// The whole grid.
    pub const ALL: Shard = Shard { index: 1, count: 1 };

    /// A checked shard.
    pub fn new(index: u64, count: u64) -> Result<Self, ShardError> {
        if count == 0 || count > 1_000_000 || index == 0 || index > count {
            return Err(ShardError::Range { index, count });
        }
        Ok(Self { index, count })
    }

    /// Whether item `i` (0-based, in the grid's item order) belongs to this shard.
    pub fn owns(&self, i: usize) -> bool {
        (i as u64) % self.count == self.index - 1
    }

    /// Parses `I/N`, `auto` or `auto/N`; `env` looks a variable up (`std::env::var` in
    /// the program, a map in tests).
    pub fn parse(text: &str, env: &dyn Fn(&str) -> Option<String>) -> Result<Self, ShardError> {
        let syntax = || ShardError::Syntax(text.to_string());
        let (left, right) = match text.split_once('/') {
            Some((l, r)) => (l.trim(), Some(r.trim())),
            None => (text.trim(), None),
        };
        let count = right
            .map(|r| r.parse::<u64>().map_err(|_| syntax()))
            .transpose()?;
        if left != "auto" {
            let index = left.parse::<u64>().map_err(|_| syntax())?;
            return Shard::new(index, count.ok_or_else(syntax)?);
        }
        let num = |var: &'static str| -> Result<Option<u64>, ShardError> {
            env(var)
                .map(|v| {
                    v.trim().parse::<u64>().map_err(|_| ShardError::BadVar {
                        var,
                        value: v.clone(),
                    })
                })
                .transpose()
        };
        if let Some(id) = num("SLURM_ARRAY_TASK_ID")? {
            let min = num("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
            let n = match (num("SLURM_ARRAY_TASK_COUNT")?, count) {
                (Some(e), Some(g)) if e != g => {
                    return Err(ShardError::CountMismatch { given: g, env: e })
                }
                (Some(e), _) => e,
                (None, Some(g)) => g,
                (None, None) => {
                    return Err(ShardError::NoCount {
                        var: "SLURM_ARRAY_TASK_ID",
                    })
                }
            };
            return Shard::new(id.saturating_sub(min).saturating_add(1), n);
        }
        for var in ["JOB_COMPLETION_INDEX", "HQ_TASK_ID"] {
            if let Some(i) = num(var)? {
                let n = count.ok_or(ShardError::NoCount { var })?;
                return Shard::new(i.saturating_add(1), n);
            }
        }
        Err(ShardError::NoScheduler)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    fn env(pairs: &[(&str, &str)]) -> impl Fn(&str) -> Option<String> {
        let m: HashMap<String, String> = pairs
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        move |k| m.get(k).cloned()
    }

    /// Catches a partition that drops or repeats an item: for several N (including N
    /// larger than the item count) every item index is owned by exactly one shard.
    #[test]
    fn every_item_in_exactly_one_shard() {
        for n in [1u64, 2, 3, 4, 7, 50] {
            for i in 0..37usize {
                let owners = (1..=n)
                    .filter(|&k| Shard::new(k, n).unwrap().owns(i))
                    .count();
                assert_eq!(owners, 1, "item {i}, {n} shards");
            }
        }
    }

    /// Catches a wrong reading of `I/N` or of a scheduler's variables: Slurm's 0- or
    /// 1-based arrays map to 1..=N through SLURM_ARRAY_TASK_MIN, the 0-based Kubernetes
    /// and HyperQueue indices need the count, and bad values are refused by name.
    #[test]
    fn parse_explicit_and_scheduler_shards() {
        let none = env(&[]);
        assert_eq!(Shard::parse("3/4", &none), Ok(Shard { index: 3, count: 4 }));
        assert!(matches!(
            Shard::parse("0/4", &none),
            Err(ShardError::Range { .. })
        ));
        assert!(matches!(
            Shard::parse("5/4", &none),
            Err(ShardError::Range { .. })
        ));
        assert!(matches!(
            Shard::parse("3", &none),
            Err(ShardError::Syntax(_))
        ));
        assert!(matches!(
            Shard::parse("a/b", &none),
            Err(ShardError::Syntax(_))
        ));
        assert_eq!(Shard::parse("auto", &none), Err(ShardError::NoScheduler));
        let slurm = env(&[
            ("SLURM_ARRAY_TASK_ID", "5"),
            ("SLURM_ARRAY_TASK_MIN", "4"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
        ]);
        assert_eq!(
            Shard::parse("auto", &slurm),
            Ok(Shard { index: 2, count: 4 })
        );
        assert_eq!(
            Shard::parse("auto/3", &slurm),
            Err(ShardError::CountMismatch { given: 3, env: 4 })
        );
        let k8s = env(&[("JOB_COMPLETION_INDEX", "0")]);
        assert_eq!(
            Shard::parse("auto/4", &k8s),
            Ok(Shard { index: 1, count: 4 })
        );
        assert_eq!(
            Shard::parse("auto", &k8s),
            Err(ShardError::NoCount {
                var: "JOB_COMPLETION_INDEX"
            })
        );
        let hq = env(&[("HQ_TASK_ID", "3")]);
        assert_eq!(
            Shard::parse("auto/4", &hq),
            Ok(Shard { index: 4, count: 4 })
        );
        assert!(matches!(
            Shard::parse("auto/3", &hq),
            Err(ShardError::Range { .. })
        ));
        let bad = env(&[("HQ_TASK_ID", "x")]);
        assert!(matches!(
            Shard::parse("auto/3", &bad),
            Err(ShardError::BadVar { .. })
        ));
    }
}
