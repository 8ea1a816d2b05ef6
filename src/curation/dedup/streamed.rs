//! Dedup over chunk features read in passes rather than held at once: the form a sharded
//! run's reduce step needs, where the features are the shards' partial results on disk, and
//! the single run uses too (on features in memory), so the two give the same answer.
//!
//! 1. k-means is trained on a seeded sample of at most `points_per_centroid · k` chunks, as
//!    faiss caps its training set (256 points per centroid by default); when there are no more
//!    chunks than that, it is trained on all of them and its own assignment is kept (the
//!    unsampled algorithm, unchanged).
//! 2. With a sample, every chunk is then assigned to its nearest final centroid, a pass in
//!    blocks.
//! 3. The largest similarity to an earlier member is a question inside one cluster, so clusters
//!    are taken in groups whose rows fit `budget_floats`, one pass each.
//!
//! Memory: the sample (or every row, when all are the sample), then one group of clusters (at
//! least the largest cluster), besides one cluster id per chunk.

use rayon::prelude::*;

use super::{
    assign, cluster_similarities, finite_norms, max_similarity_to_earlier, shuffled_members, spherical_kmeans,
    uniform_width, Clustering, Similarity, SplitMix64, Tolerance, ASSIGN_BLOCK, GATHER_CAP,
};
use crate::error::Error;

/// Rows of chunk features that can be read in passes.
pub trait FeatureRows: Sync {
    fn len(&self) -> usize;

    fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Calls `f(i, row)` for every row `i` that `wanted` accepts, in ascending order of `i`.
    fn scan(&self, wanted: &dyn Fn(usize) -> bool, f: &mut dyn FnMut(usize, &[f32])) -> Result<(), Error>;
}

impl FeatureRows for Vec<Vec<f32>> {
    fn len(&self) -> usize {
        Vec::len(self)
    }

    fn scan(&self, wanted: &dyn Fn(usize) -> bool, f: &mut dyn FnMut(usize, &[f32])) -> Result<(), Error> {
        for (i, row) in self.iter().enumerate() {
            if wanted(i) {
                f(i, row);
            }
        }
        Ok(())
    }
}

/// How the dedup step bounds its work and memory.
#[derive(Clone, Copy, Debug)]
pub struct DedupLimits {
    /// k-means trains on at most this many chunks per centroid (faiss's default is 256).
    pub points_per_centroid: usize,
    /// Rows of one group of clusters held at once, in floats.
    pub budget_floats: usize,
}

/// What dedup found.
#[derive(Clone, Debug, PartialEq)]
pub struct Dedup {
    pub similarities: Vec<Similarity>,
    pub clusters: usize,
    /// Chunks k-means was trained on.
    pub sample: usize,
}

/// The seeded sample of `count` of `n` indices, ascending (Floyd's algorithm: `count` draws).
fn sample_indices(n: usize, count: usize, seed: u64) -> Vec<usize> {
    let mut rng = SplitMix64::new(seed ^ 0x5A4D_97E5_0000_0001);
    let mut chosen = std::collections::HashSet::with_capacity(count);
    for j in n - count..n {
        let t = rng.below(j + 1);
        if !chosen.insert(t) {
            chosen.insert(j);
        }
    }
    let mut out: Vec<usize> = chosen.into_iter().collect();
    out.sort_unstable();
    out
}

fn read_rows(rows: &dyn FeatureRows, wanted: &dyn Fn(usize) -> bool) -> Result<(Vec<usize>, Vec<Vec<f32>>), Error> {
    let (mut ids, mut out) = (Vec::new(), Vec::new());
    rows.scan(wanted, &mut |i, row| {
        ids.push(i);
        out.push(row.to_vec());
    })?;
    Ok((ids, out))
}

fn shape_error(what: &str) -> Error {
    Error::Table { file: String::new(), message: format!("dedup features: {what}") }
}

/// Spherical k-means (k clusters, `iterations`, `seed`) of `rows` and every row's largest
/// similarity to an earlier member of its cluster, within `limits`.
pub fn dedup_rows(
    rows: &dyn FeatureRows,
    k: usize,
    iterations: usize,
    seed: u64,
    limits: DedupLimits,
) -> Result<Dedup, Error> {
    let n = rows.len();
    if n == 0 {
        return Ok(Dedup { similarities: vec![], clusters: 0, sample: 0 });
    }
    let k = k.min(n).max(1);
    let cap = limits.points_per_centroid.max(1).saturating_mul(k);
    if n <= cap {
        // Every chunk is the sample: the unsampled algorithm, on rows in memory.
        let (_, x) = read_rows(rows, &|_| true)?;
        let clustering = spherical_kmeans(&x, k, iterations, seed);
        let similarities = max_similarity_to_earlier(&x, &clustering, seed);
        return Ok(Dedup { similarities, clusters: clustering.centroids.len(), sample: n });
    }
    let picked = sample_indices(n, cap, seed);
    let mut in_sample = vec![false; n];
    picked.iter().for_each(|i| in_sample[*i] = true);
    let (_, sample) = read_rows(rows, &|i| in_sample[i])?;
    drop(in_sample);
    let trained = spherical_kmeans(&sample, k, iterations, seed);
    let d = uniform_width(&sample).ok_or_else(|| shape_error("rows of different widths"))?;
    drop(sample);
    let k = trained.centroids.len();
    let centroids: Vec<f32> = trained.centroids.iter().flatten().copied().collect();
    let tol = Tolerance::new(d);

    // Every chunk to its nearest final centroid, a block of rows at a time.
    let mut assignment = vec![0usize; n];
    let mut block: Vec<Vec<f32>> = Vec::with_capacity(ASSIGN_BLOCK * 4);
    let mut block_ids: Vec<usize> = Vec::with_capacity(ASSIGN_BLOCK * 4);
    let flush = |block: &mut Vec<Vec<f32>>, ids: &mut Vec<usize>, assignment: &mut [usize]| -> Result<(), Error> {
        if block.is_empty() {
            return Ok(());
        }
        if uniform_width(block) != Some(d) {
            return Err(shape_error("rows of different widths"));
        }
        let norms = finite_norms(block).ok_or_else(|| shape_error("a row is not finite"))?;
        for (i, (c, _)) in ids.iter().zip(assign(block, d, &norms, &centroids, k, tol)) {
            assignment[*i] = c;
        }
        block.clear();
        ids.clear();
        Ok(())
    };
    let mut failed = None;
    rows.scan(&|_| true, &mut |i, row| {
        block.push(row.to_vec());
        block_ids.push(i);
        if block.len() == ASSIGN_BLOCK * 4 && failed.is_none() {
            failed = flush(&mut block, &mut block_ids, &mut assignment).err();
        }
    })?;
    if let Some(e) = failed {
        return Err(e);
    }
    flush(&mut block, &mut block_ids, &mut assignment)?;

    let clustering = Clustering { assignment, centroids: trained.centroids };
    let members = shuffled_members(&clustering, seed);
    let mut similarities = vec![Similarity { max_sim: f64::NAN, most_similar: None }; n];
    // Clusters in groups whose rows fit the budget (a cluster larger than it is a group alone).
    let per_group = (limits.budget_floats / d.max(1)).max(1);
    let mut groups: Vec<Vec<usize>> = vec![Vec::new()];
    let mut filled = 0;
    for (c, m) in members.iter().enumerate() {
        if filled + m.len() > per_group && filled > 0 {
            groups.push(Vec::new());
            filled = 0;
        }
        groups.last_mut().expect("one group").push(c);
        filled += m.len();
    }
    let mut local_of = vec![u32::MAX; n];
    for group in groups {
        let mut in_group = vec![false; k];
        group.iter().for_each(|c| in_group[*c] = true);
        let (ids, local) = read_rows(rows, &|i| in_group[clustering.assignment[i]])?;
        for (slot, i) in ids.iter().enumerate() {
            local_of[*i] = slot as u32;
        }
        let norms = finite_norms(&local).ok_or_else(|| shape_error("a row is not finite"))?;
        let found: Vec<Vec<(usize, Similarity)>> = group
            .par_iter()
            .map(|c| {
                let order: Vec<usize> = members[*c].iter().map(|i| local_of[*i] as usize).collect();
                cluster_similarities(&local, d, &norms, tol, &order, GATHER_CAP)
            })
            .collect();
        for (slot, s) in found.into_iter().flatten() {
            similarities[ids[slot]] = Similarity { max_sim: s.max_sim, most_similar: s.most_similar.map(|j| ids[j]) };
        }
    }
    Ok(Dedup { similarities, clusters: k, sample: cap })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rows(n: usize, d: usize, seed: u64) -> Vec<Vec<f32>> {
        let mut rng = SplitMix64::new(seed);
        (0..n)
            .map(|i| {
                // Near-duplicates in groups of five, so there is something to find.
                let base = (i / 5) as f64;
                let mut v: Vec<f32> =
                    (0..d).map(|j| ((base * 0.37 + j as f64).sin() + 0.01 * rng.next_f64()) as f32).collect();
                let norm = v.iter().map(|x| (*x as f64).powi(2)).sum::<f64>().sqrt();
                v.iter_mut().for_each(|x| *x = (*x as f64 / norm) as f32);
                v
            })
            .collect()
    }

    #[test]
    fn without_a_sample_it_is_the_unsampled_algorithm() {
        let x = rows(300, 16, 1);
        let limits = DedupLimits { points_per_centroid: 256, budget_floats: 1 << 20 };
        let found = dedup_rows(&x, 17, 50, 9, limits).unwrap();
        let clustering = spherical_kmeans(&x, 17, 50, 9);
        assert_eq!(found.similarities, max_similarity_to_earlier(&x, &clustering, 9));
        assert_eq!(found.sample, 300);
    }

    #[test]
    fn a_small_budget_gives_what_a_large_one_gives() {
        let x = rows(2000, 24, 2);
        let big = DedupLimits { points_per_centroid: 16, budget_floats: 1 << 24 };
        let small = DedupLimits { points_per_centroid: 16, budget_floats: 24 * 50 };
        let a = dedup_rows(&x, 45, 30, 3, big).unwrap();
        let b = dedup_rows(&x, 45, 30, 3, small).unwrap();
        assert_eq!(a.sample, 16 * 45);
        assert_eq!(a, b);
        // Near-duplicates were found: most later members of a group are > 0.99 similar.
        let high = a.similarities.iter().filter(|s| s.max_sim > 0.99).count();
        assert!(high > 1000, "{high}");
        // Every chunk has a cluster-mate that came first, or none.
        for (i, s) in a.similarities.iter().enumerate() {
            if let Some(j) = s.most_similar {
                assert_ne!(i, j);
            }
        }
    }

    #[test]
    fn the_sample_is_seeded_and_without_repeats() {
        let a = sample_indices(1000, 100, 5);
        assert_eq!(a, sample_indices(1000, 100, 5));
        assert_ne!(a, sample_indices(1000, 100, 6));
        assert_eq!(a.len(), 100);
        assert!(a.windows(2).all(|w| w[0] < w[1]) && *a.last().unwrap() < 1000);
    }
}
