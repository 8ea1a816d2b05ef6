//! `--shard K/N`: which episodes a sharded run's shard K of N owns.
//!
//! Shard K owns the contiguous range `[floor(K·n/N), floor((K+1)·n/N))` of the source's
//! canonical episode order (n episodes). Each shard computes its range from n alone, with no
//! listing of the other shards' work; the ranges are disjoint, cover every episode, differ in
//! size by at most one, and taken in K order they are the single run's order. Contiguity is what
//! lets `merge` of the shard outputs in K order reproduce the single run's episode order and keys.

use std::fmt;
use std::ops::Range;
use std::str::FromStr;

use scizor_episode::{DatasetInfo, DriverError, Episode, EpisodeEntry, EpisodeScores, Source};

use crate::curation::dedup::SplitMix64;

/// Shard `index` of `count` (index counted from 0).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct ShardSpec {
    pub index: usize,
    pub count: usize,
}

impl ShardSpec {
    /// The one shard of an unsharded run.
    pub const WHOLE: ShardSpec = ShardSpec { index: 0, count: 1 };

    /// The episodes of `episodes` (in canonical order) this shard owns.
    pub fn range(&self, episodes: usize) -> Range<usize> {
        // u128: K·n cannot overflow for any usize n and N.
        let bound = |k: usize| ((k as u128 * episodes as u128) / self.count as u128) as usize;
        bound(self.index)..bound(self.index + 1)
    }

    pub fn is_whole(&self) -> bool {
        self.count == 1
    }
}

impl fmt::Display for ShardSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl FromStr for ShardSpec {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        let bad = || format!("'{s}' is not a shard: write K/N with 0 <= K < N, for example 3/16");
        let (k, n) = s.split_once('/').ok_or_else(bad)?;
        let index: usize = k.trim().parse().map_err(|_| bad())?;
        let count: usize = n.trim().parse().map_err(|_| bad())?;
        if count == 0 || index >= count {
            return Err(format!("shard {s}: K must be below N (K counts from 0), and N at least 1"));
        }
        Ok(ShardSpec { index, count })
    }
}

/// Some episodes of a Source, seen as a Source of their own: what a shard scores, and the
/// seeded sample a progress model trains on. Reading only: `as_any` is the view itself, so a
/// sink of the source's format never copies through it by the wrong index (writes restrict the
/// plan instead).
pub struct EpisodeSubset<'a> {
    inner: &'a dyn Source,
    /// Indices into the inner source, ascending.
    indices: Vec<usize>,
    episodes: Vec<EpisodeEntry>,
}

impl<'a> EpisodeSubset<'a> {
    pub fn new(inner: &'a dyn Source, indices: Vec<usize>) -> Self {
        let episodes = indices.iter().map(|i| inner.episodes()[*i].clone()).collect();
        Self { inner, indices, episodes }
    }

    pub fn range(inner: &'a dyn Source, range: Range<usize>) -> Self {
        Self::new(inner, range.collect())
    }

    /// A seeded sample of at most `count` episodes, in dataset order (all when fewer).
    pub fn sample(inner: &'a dyn Source, count: usize, seed: u64) -> Self {
        let n = inner.episodes().len();
        let mut all: Vec<usize> = (0..n).collect();
        if count < n {
            // A partial Fisher-Yates shuffle: the first `count` places are the sample.
            let mut rng = SplitMix64::new(seed ^ 0x5A3D_1E00_7EA1);
            for i in 0..count {
                let j = i + rng.below(n - i);
                all.swap(i, j);
            }
            all.truncate(count);
            all.sort_unstable();
        }
        Self::new(inner, all)
    }
}

impl Source for EpisodeSubset<'_> {
    fn info(&self) -> &DatasetInfo {
        self.inner.info()
    }

    fn episodes(&self) -> &[EpisodeEntry] {
        &self.episodes
    }

    fn read_episode(&self, index: usize) -> Result<Episode, DriverError> {
        self.inner.read_episode(self.indices[index])
    }

    fn read_columns(&self, index: usize, keys: &[&str]) -> Result<Episode, DriverError> {
        self.inner.read_columns(self.indices[index], keys)
    }

    fn native_scores(&self, index: usize) -> Result<Option<EpisodeScores>, DriverError> {
        self.inner.native_scores(self.indices[index])
    }

    fn as_any(&self) -> &dyn std::any::Any {
        // Nothing to downcast to: a sink of the inner format must not take the view's indices
        // for the inner source's.
        &()
    }

    fn episode_tasks(&self, index: usize) -> Result<Vec<String>, DriverError> {
        self.inner.episode_tasks(self.indices[index])
    }

    fn release_episode(&self, index: usize) {
        self.inner.release_episode(self.indices[index])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_partition_the_episodes_in_order() {
        for n in [0usize, 1, 2, 7, 100, 101] {
            for count in [1usize, 2, 3, 4, 16] {
                let ranges: Vec<Range<usize>> = (0..count).map(|index| ShardSpec { index, count }.range(n)).collect();
                assert_eq!(ranges[0].start, 0);
                assert_eq!(ranges[count - 1].end, n);
                for w in ranges.windows(2) {
                    assert_eq!(w[0].end, w[1].start, "n {n} count {count}");
                }
                let sizes: Vec<usize> = ranges.iter().map(|r| r.len()).collect();
                assert!(sizes.iter().max().unwrap() - sizes.iter().min().unwrap() <= 1, "{sizes:?}");
            }
        }
        assert_eq!(ShardSpec { index: 1, count: 4 }.range(10), 2..5);
    }

    #[test]
    fn parsing_refuses_what_is_not_a_shard() {
        assert_eq!("3/16".parse::<ShardSpec>(), Ok(ShardSpec { index: 3, count: 16 }));
        for bad in ["4/4", "0/0", "-1/4", "1", "a/b", "1/2/3", ""] {
            assert!(bad.parse::<ShardSpec>().is_err(), "{bad}");
        }
    }
}
