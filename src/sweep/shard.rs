//! `--shard I/N`: slice `I` of `N` of a plan's cells, contiguous and balanced (sizes differ by
//! at most one), so that the shards partition the cells exactly and a shard keeps the runs
//! of one scene and seed together (they share a set-up).

use std::ops::Range;
use std::str::FromStr;

use anyhow::{Context, Error, Result, ensure};

use super::slurm::MAX_SHARDS;

/// Slice `index` of `count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// `I`, from 0.
    pub index: usize,
    /// `N`.
    pub count: usize,
}

impl Shard {
    /// The whole plan.
    pub const ALL: Shard = Shard { index: 0, count: 1 };

    /// The indices of the cells of this shard among `cells`.
    pub fn range(&self, cells: usize) -> Range<usize> {
        let at = |i: usize| {
            // i * cells / count without overflow (cells <= MAX_CELLS, count <= MAX_SHARDS).
            (i as u128 * cells as u128 / self.count as u128) as usize
        };
        at(self.index)..at(self.index + 1)
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl FromStr for Shard {
    type Err = Error;

    fn from_str(s: &str) -> Result<Shard> {
        let (i, n) = s
            .split_once('/')
            .with_context(|| format!("shard `{s}`: want I/N, e.g. 0/4"))?;
        let index: usize = i
            .trim()
            .parse()
            .with_context(|| format!("shard `{s}`: I is not a whole number"))?;
        let count: usize = n
            .trim()
            .parse()
            .with_context(|| format!("shard `{s}`: N is not a whole number"))?;
        ensure!(
            (1..=MAX_SHARDS).contains(&count),
            "shard `{s}`: N must be 1 to {MAX_SHARDS}"
        );
        ensure!(index < count, "shard `{s}`: I must be 0 to N - 1");
        Ok(Shard { index, count })
    }
}
