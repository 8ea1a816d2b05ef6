//! State-action deduplication as the SCIZOR reference does it (scizor-method.md §6): a joint
//! embedding per chunk, spherical k-means, and for every chunk its largest cosine similarity
//! to the members of its cluster that come before it in a seeded order. The first member of a
//! group of duplicates therefore always survives; a singleton cluster has no similarity (NaN).

use rayon::prelude::*;

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum DedupError {
    #[error("modality weights must sum to 1, got {0}")]
    Weights(f64),
    #[error("modality {modality} has {found} chunks, expected {expected}")]
    ChunkCount { modality: usize, found: usize, expected: usize },
    #[error("modality {modality}: chunk {chunk} has {found} values, expected {expected}")]
    Width { modality: usize, chunk: usize, found: usize, expected: usize },
}

/// SplitMix64: a tiny, well-mixed, seedable generator, so clustering is reproducible from the
/// seed alone on every platform.
pub struct SplitMix64(u64);

impl SplitMix64 {
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    pub fn below(&mut self, n: usize) -> usize {
        (self.next_f64() * n as f64) as usize % n.max(1)
    }
}

/// The joint feature of every chunk: per modality, x + 1e-6, scaled to unit length, times
/// sqrt(weight), then concatenated, so z_a . z_b = sum_m w_m cos_m(a, b) and |z| = 1.
pub fn joint_features(modalities: &[(&[Vec<f32>], f64)]) -> Result<Vec<Vec<f32>>, DedupError> {
    let total: f64 = modalities.iter().map(|(_, w)| w).sum();
    if (total - 1.0).abs() > 1e-9 {
        return Err(DedupError::Weights(total));
    }
    let chunks = modalities.first().map(|(m, _)| m.len()).unwrap_or(0);
    let mut out = vec![Vec::new(); chunks];
    for (modality, (values, weight)) in modalities.iter().enumerate() {
        if values.len() != chunks {
            return Err(DedupError::ChunkCount { modality, found: values.len(), expected: chunks });
        }
        let width = values.first().map(Vec::len).unwrap_or(0);
        for (chunk, x) in values.iter().enumerate() {
            if x.len() != width {
                return Err(DedupError::Width { modality, chunk, found: x.len(), expected: width });
            }
            let shifted: Vec<f64> = x.iter().map(|v| *v as f64 + 1e-6).collect();
            let norm = shifted.iter().map(|v| v * v).sum::<f64>().sqrt().max(f64::MIN_POSITIVE);
            let scale = weight.sqrt() / norm;
            out[chunk].extend(shifted.iter().map(|v| (v * scale) as f32));
        }
    }
    Ok(out)
}

fn dot(a: &[f32], b: &[f32]) -> f64 {
    a.iter().zip(b).map(|(x, y)| *x as f64 * *y as f64).sum()
}

fn normalize(v: &mut [f32]) {
    let norm = v.iter().map(|x| (*x as f64).powi(2)).sum::<f64>().sqrt();
    if norm > 0.0 {
        v.iter_mut().for_each(|x| *x = (*x as f64 / norm) as f32);
    }
}

/// The result of clustering.
#[derive(Clone, Debug, PartialEq)]
pub struct Clustering {
    pub assignment: Vec<usize>,
    pub centroids: Vec<Vec<f32>>,
}

fn nearest(x: &[f32], centroids: &[Vec<f32>]) -> (usize, f64) {
    centroids
        .iter()
        .enumerate()
        .map(|(c, centroid)| (c, dot(x, centroid)))
        .fold((0, f64::NEG_INFINITY), |best, cur| if cur.1 > best.1 { cur } else { best })
}

/// Spherical k-means on unit vectors: k-means++ seeding (distance 1 - cos), Lloyd iterations
/// assigning by largest inner product (in parallel) and re-normalising centroids, until no
/// assignment changes. `k` is clamped to the number of points; an emptied cluster is moved to
/// the point farthest from its centroid.
pub fn spherical_kmeans(x: &[Vec<f32>], k: usize, iterations: usize, seed: u64) -> Clustering {
    let n = x.len();
    let k = k.min(n).max(usize::from(n > 0));
    if n == 0 {
        return Clustering { assignment: vec![], centroids: vec![] };
    }
    let mut rng = SplitMix64::new(seed);
    let mut centroids = vec![x[rng.below(n)].clone()];
    let mut distance: Vec<f64> = x.par_iter().map(|p| (1.0 - dot(p, &centroids[0])).max(0.0)).collect();
    while centroids.len() < k {
        let weights: Vec<f64> = distance.iter().map(|d| d * d).collect();
        let total: f64 = weights.iter().sum();
        let pick = if total <= 0.0 {
            rng.below(n)
        } else {
            let mut target = rng.next_f64() * total;
            weights.iter().position(|w| {
                target -= w;
                target < 0.0
            })
            .unwrap_or(n - 1)
        };
        let c = x[pick].clone();
        distance.par_iter_mut().zip(x.par_iter()).for_each(|(d, p)| *d = d.min((1.0 - dot(p, &c)).max(0.0)));
        centroids.push(c);
    }
    let mut assignment = vec![usize::MAX; n];
    for _ in 0..iterations.max(1) {
        let nearest_now: Vec<(usize, f64)> = x.par_iter().map(|p| nearest(p, &centroids)).collect();
        let changed = nearest_now.iter().zip(&assignment).any(|((c, _), a)| c != a);
        assignment = nearest_now.iter().map(|(c, _)| *c).collect();
        let dim = x[0].len();
        let mut sums = vec![vec![0f64; dim]; k];
        let mut counts = vec![0usize; k];
        for (p, c) in x.iter().zip(&assignment) {
            counts[*c] += 1;
            sums[*c].iter_mut().zip(p).for_each(|(s, v)| *s += *v as f64);
        }
        for c in 0..k {
            if counts[c] == 0 {
                // An empty cluster takes the point that fits its own cluster worst.
                let worst = nearest_now
                    .iter()
                    .enumerate()
                    .min_by(|a, b| a.1 .1.total_cmp(&b.1 .1))
                    .map(|(i, _)| i)
                    .unwrap_or(0);
                centroids[c] = x[worst].clone();
            } else {
                centroids[c] = sums[c].iter().map(|s| *s as f32).collect();
                normalize(&mut centroids[c]);
            }
        }
        if !changed {
            break;
        }
    }
    Clustering { assignment, centroids }
}

/// Every chunk's largest cosine similarity to an earlier member of its cluster.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Similarity {
    /// max(0, max over earlier members of z_i . z_j); 0 for a cluster's first member and NaN
    /// for a singleton cluster, as the reference writes them.
    pub max_sim: f64,
    /// The chunk it is most similar to, when it has an earlier member.
    pub most_similar: Option<usize>,
}

/// Orders each cluster by a seeded shuffle (the reference's `random` ordering) and compares
/// every member with the members before it.
pub fn max_similarity_to_earlier(x: &[Vec<f32>], clustering: &Clustering, seed: u64) -> Vec<Similarity> {
    let k = clustering.centroids.len();
    let mut members: Vec<Vec<usize>> = vec![Vec::new(); k];
    for (i, c) in clustering.assignment.iter().enumerate() {
        members[*c].push(i);
    }
    let mut rng = SplitMix64::new(seed ^ 0x005E_ED0F_DED0);
    for m in &mut members {
        for i in (1..m.len()).rev() {
            let j = rng.below(i + 1);
            m.swap(i, j);
        }
    }
    let per_cluster: Vec<Vec<(usize, Similarity)>> = members
        .par_iter()
        .map(|order| {
            if order.len() == 1 {
                return vec![(order[0], Similarity { max_sim: f64::NAN, most_similar: None })];
            }
            order
                .iter()
                .enumerate()
                .map(|(pos, &i)| {
                    let best = order[..pos]
                        .iter()
                        .map(|&e| (e, dot(&x[i], &x[e])))
                        .fold(None, |best: Option<(usize, f64)>, cur| match best {
                            Some(b) if b.1 >= cur.1 => Some(b),
                            _ => Some(cur),
                        });
                    let (most_similar, sim) = match best {
                        Some((e, s)) => (Some(e), s.max(0.0)),
                        None => (None, 0.0),
                    };
                    (i, Similarity { max_sim: sim, most_similar })
                })
                .collect()
        })
        .collect();
    let mut out = vec![Similarity { max_sim: f64::NAN, most_similar: None }; x.len()];
    for (i, s) in per_cluster.into_iter().flatten() {
        out[i] = s;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn random_vectors(n: usize, dim: usize, seed: u64) -> Vec<Vec<f32>> {
        let mut rng = SplitMix64::new(seed);
        (0..n).map(|_| (0..dim).map(|_| (rng.next_f64() * 2.0 - 1.0) as f32).collect()).collect()
    }

    fn features(images: &[Vec<f32>], actions: &[Vec<f32>]) -> Vec<Vec<f32>> {
        joint_features(&[(images, 0.8), (actions, 0.2)]).unwrap()
    }

    #[test]
    fn joint_features_weight_each_modality_cosine() {
        let images = vec![vec![1.0, 0.0], vec![0.0, 1.0]];
        let actions = vec![vec![3.0, 4.0, 0.0], vec![3.0, 4.0, 0.0]];
        let z = features(&images, &actions);
        let norm: f64 = z[0].iter().map(|v| (*v as f64).powi(2)).sum();
        assert!((norm - 1.0).abs() < 1e-6);
        // Images orthogonal (cos ~ 0), actions identical (cos 1): 0.8 * 0 + 0.2 * 1.
        assert!((dot(&z[0], &z[1]) - 0.2).abs() < 1e-5, "{}", dot(&z[0], &z[1]));
        assert_eq!(joint_features(&[(&images, 0.7), (&actions, 0.2)]), Err(DedupError::Weights(0.8999999999999999)));
    }

    #[test]
    fn a_chunk_copied_into_two_episodes_is_flagged_once() {
        let mut images = random_vectors(40, 32, 1);
        let mut actions = random_vectors(40, 56, 2);
        images[33] = images[5].clone();
        actions[33] = actions[5].clone();
        let z = features(&images, &actions);
        for seed in 0..5 {
            let clusters = spherical_kmeans(&z, 6, 100, seed);
            assert_eq!(clusters.assignment[5], clusters.assignment[33]);
            let sims = max_similarity_to_earlier(&z, &clusters, seed);
            let flagged: Vec<usize> = (0..40).filter(|i| sims[*i].max_sim > 0.99).collect();
            assert_eq!(flagged.len(), 1, "seed {seed}: {flagged:?}");
            let (copy, original) = if flagged[0] == 5 { (5, 33) } else { (33, 5) };
            assert_eq!(sims[copy].most_similar, Some(original));
        }
    }

    #[test]
    fn near_identical_chunks_are_flagged_and_distinct_ones_are_not() {
        let mut images = random_vectors(30, 32, 3);
        let actions = random_vectors(30, 56, 4);
        let mut actions_near = actions.clone();
        // Chunk 20 is chunk 2 with a little noise: cosine well above 0.99.
        images[20] = images[2].iter().map(|v| v + 0.001).collect();
        actions_near[20] = actions[2].iter().map(|v| v * 1.001).collect();
        let z = features(&images, &actions_near);
        let clusters = spherical_kmeans(&z, 4, 100, 7);
        let sims = max_similarity_to_earlier(&z, &clusters, 7);
        let above: Vec<usize> = (0..30).filter(|i| sims[*i].max_sim > 0.99).collect();
        assert_eq!(above.len(), 1);
        assert!(above[0] == 2 || above[0] == 20);
        // Random distinct chunks in 88 dimensions stay far below the threshold.
        let distinct = features(&random_vectors(30, 32, 5), &random_vectors(30, 56, 6));
        let c = spherical_kmeans(&distinct, 4, 100, 7);
        assert!(max_similarity_to_earlier(&distinct, &c, 7).iter().all(|s| s.max_sim.is_nan() || s.max_sim < 0.9));
    }

    #[test]
    fn k_is_clamped_singletons_are_nan_and_firsts_are_zero() {
        let z = features(&random_vectors(3, 8, 8), &random_vectors(3, 8, 9));
        let clusters = spherical_kmeans(&z, 5000, 100, 0);
        assert_eq!(clusters.centroids.len(), 3);
        let sims = max_similarity_to_earlier(&z, &clusters, 0);
        assert!(sims.iter().all(|s| s.max_sim.is_nan() && s.most_similar.is_none()));
        let one = spherical_kmeans(&z, 1, 100, 0);
        let sims = max_similarity_to_earlier(&z, &one, 0);
        assert_eq!(sims.iter().filter(|s| s.max_sim == 0.0 && s.most_similar.is_none()).count(), 1);
    }

    #[test]
    fn kmeans_separates_clear_groups_and_is_reproducible() {
        let mut points = Vec::new();
        for g in 0..3 {
            for i in 0..20 {
                let mut v = vec![0.01f32 * i as f32; 6];
                v[g] = 1.0;
                normalize(&mut v);
                points.push(v);
            }
        }
        let a = spherical_kmeans(&points, 3, 100, 42);
        for g in 0..3 {
            let first = a.assignment[g * 20];
            assert!(a.assignment[g * 20..(g + 1) * 20].iter().all(|c| *c == first));
        }
        assert_eq!(a, spherical_kmeans(&points, 3, 100, 42));
    }
}
