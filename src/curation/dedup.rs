//! State-action deduplication as the SCIZOR reference does it (scizor-method.md §6): a joint
//! embedding per chunk, spherical k-means, and for every chunk its largest cosine similarity
//! to the members of its cluster that come before it in a seeded order. The first member of a
//! group of duplicates therefore always survives; a singleton cluster has no similarity (NaN).

use rayon::prelude::*;

use crate::error::Error;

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
pub fn joint_features(modalities: &[(&[Vec<f32>], f64)]) -> Result<Vec<Vec<f32>>, Error> {
    let total: f64 = modalities.iter().map(|(_, w)| w).sum();
    if (total - 1.0).abs() > 1e-9 {
        return Err(Error::Weights(total));
    }
    let chunks = modalities.first().map(|(m, _)| m.len()).unwrap_or(0);
    let mut out = vec![Vec::new(); chunks];
    for (modality, (values, weight)) in modalities.iter().enumerate() {
        if values.len() != chunks {
            return Err(Error::ChunkCount { modality, found: values.len(), expected: chunks });
        }
        let width = values.first().map(Vec::len).unwrap_or(0);
        for (chunk, x) in values.iter().enumerate() {
            if x.len() != width {
                return Err(Error::Width { modality, chunk, found: x.len(), expected: width });
            }
            let shifted: Vec<f64> = x.iter().map(|v| *v as f64 + 1e-6).collect();
            let norm = shifted.iter().map(|v| v * v).sum::<f64>().sqrt().max(f64::MIN_POSITIVE);
            let scale = weight.sqrt() / norm;
            out[chunk].extend(shifted.iter().map(|v| (v * scale) as f32));
        }
    }
    Ok(out)
}

mod kernels;
pub mod streamed;

use kernels::{fast_dot, fast_dot_i8};

// How the fast paths keep the reference's results.
//
// The reference compares every pair with an f64 dot product (`dot`). The fast paths compute the
// same products in f32 with a blocked SGEMM (matrixmultiply), parallel over row blocks, and use
// them only to decide: whatever the summation order, |fl32(a.b) - a.b| <= gamma_d |a| |b| with
// gamma_d = d u / (1 - d u), u = 2^-24 (and the f64 sum is within gamma_d of the exact value
// with u = 2^-53). Every decision whose outcome an f32 estimate cannot settle within that bound
// (two centroids within two bounds of the best, a k-means++ distance that might drop) is redone
// with `dot` itself, and every value that is returned or fed to the seeded sampling is `dot`'s.
// (The k-means++ passes screen with a quantised copy of the rows instead, under the same rule
// with that copy's own bound: see `Quantized`.) The results are therefore those of the
// one-pair-at-a-time reference bit for bit, at SGEMM speed. The reference is kept in
// `reference`; it serves the input the bounds do not cover (ragged, non-finite or huge rows).

/// The reference's dot product: f64 products (exact for f32 inputs), summed in order.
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

/// Rows per SGEMM block in the assignment step (matrixmultiply packs the centroids once per
/// block, so larger blocks amortise that; the block's scores are ASSIGN_BLOCK x k floats).
const ASSIGN_BLOCK: usize = 1024;
/// Rows per SGEMM block in the within-cluster Gram matrices.
const ROW_BLOCK: usize = 256;
/// Columns (earlier members) per Gram tile, so a tile is at most ROW_BLOCK x COL_BLOCK floats.
const COL_BLOCK: usize = 1024;
/// A cluster whose gathered rows exceed this many floats (64 MiB) is gathered tile by tile.
const GATHER_CAP: usize = 1 << 24;

/// How far an f32 dot product of `d` terms may be from the reference's `dot`.
#[derive(Clone, Copy)]
struct Tolerance {
    /// per unit of |a| |b|: gamma_d in f32 plus gamma_d in f64, with a margin
    relative: f64,
    /// for f32 underflow: d times the subnormal spacing, with a margin
    absolute: f64,
}

impl Tolerance {
    fn new(d: usize) -> Self {
        let d32 = d as f64 / (1u64 << 24) as f64;
        let d64 = d as f64 / (1u64 << 53) as f64;
        let relative = if d32 >= 0.5 { f64::INFINITY } else { 1.01 * (d32 / (1.0 - d32) + d64 / (1.0 - d64)) + 1e-15 };
        Self { relative, absolute: 4.0 * (d as f64 + 1.0) * f64::powi(2.0, -149) }
    }

    fn pair(self, norm_a: f64, norm_b: f64) -> f64 {
        self.relative * norm_a * norm_b + self.absolute
    }
}

/// The common width of the rows, if they have one (and it is below 2^22, where the f32 bound
/// stops being useful).
fn uniform_width(x: &[Vec<f32>]) -> Option<usize> {
    let d = x.first().map(Vec::len)?;
    (d < 1 << 22 && x.iter().all(|r| r.len() == d)).then_some(d)
}

/// Euclidean norms in f64, or None when a row is not finite or so long that an f32 product
/// could overflow (the reference, which then runs itself, handles those).
fn finite_norms(x: &[Vec<f32>]) -> Option<Vec<f64>> {
    let norms: Vec<f64> =
        x.par_iter().with_min_len(256).map(|r| r.iter().map(|v| (*v as f64).powi(2)).sum::<f64>().sqrt()).collect();
    norms.iter().all(|n| *n <= 1e18).then_some(norms)
}

fn gather(x: &[Vec<f32>], rows: impl IntoIterator<Item = usize>, buf: &mut Vec<f32>) {
    buf.clear();
    for i in rows {
        buf.extend_from_slice(&x[i]);
    }
}

/// out[i * n + j] = a_i . b_j for a (m x d) and b (n x d), both row-major, in f32.
fn gemm_abt(m: usize, n: usize, d: usize, a: &[f32], b: &[f32], out: &mut [f32]) {
    assert!(a.len() >= m * d && b.len() >= n * d && out.len() >= m * n);
    if m == 0 || n == 0 {
        return;
    }
    if d == 0 {
        out[..m * n].fill(0.0);
        return;
    }
    // SAFETY: the asserts above keep every access of sgemm (a: m x d with strides (d, 1), b read
    // as the d x n matrix b^T with strides (1, d), out: m x n with strides (n, 1)) in bounds.
    unsafe {
        matrixmultiply::sgemm(
            m,
            d,
            n,
            1.0,
            a.as_ptr(),
            d as isize,
            1,
            b.as_ptr(),
            1,
            d as isize,
            0.0,
            out.as_mut_ptr(),
            n as isize,
            1,
        );
    }
}

/// The k-means++ screening pass, one per new centre: an estimate of every point's inner product
/// with the centre and a bound on its distance from `dot`. These passes read every point once
/// per centre and are bound by memory bandwidth, so with k >= 64 they read a one-byte-per-value
/// copy of the unit rows first (`Quantized`, a quarter of the f32 traffic), then, for the few
/// points that copy cannot settle, a second byte per value; `Single` reads the f32 rows.
enum Screen {
    Single(fn(&[f32], &[f32]) -> f32),
    Quantized(Quantized),
}

impl Screen {
    fn new(x: &[Vec<f32>], d: usize, norms: &[f64], k: usize) -> Self {
        // Building the copy costs about as much as 30 f32 passes.
        if k >= 64 {
            Screen::Quantized(Quantized::new(x, d, norms))
        } else {
            Screen::Single(fast_dot())
        }
    }
}

/// Every row y = x / |x| as s1 q1 + s2 q2 + r2 with q1, q2 in [-127, 127] (i8) and per-row
/// scales: q1 the row rounded on a grid of max|y| / 127, q2 its residual rounded on a grid of
/// max|residual| / 127. With e1 = |y - s1 q1| and e2 = |r2| (kept per row) and the f32 sum's
/// gamma_d, |x| s1 (q1 . c) is within |x| |c| (e1 + gamma_d (1 + e1)) of x . c, and adding
/// |x| s2 (q2 . c) brings that to |x| |c| (e2 + gamma_d (2 + 2 e1 + e2)); for unit rows of
/// 1024 Gaussian-like values e1 is about 8e-3 and e2 about 3e-5.
struct Quantized {
    d: usize,
    coarse: Vec<i8>,
    fine: Vec<i8>,
    /// (s1, s2) per row
    scales: Vec<(f32, f32)>,
    /// (e1, e2) per row, rounded up
    residuals: Vec<(f64, f64)>,
    gamma: f64,
    /// allowance for f32 underflow
    absolute: f64,
    qdot: fn(&[i8], &[f32]) -> f32,
}

impl Quantized {
    fn new(x: &[Vec<f32>], d: usize, norms: &[f64]) -> Self {
        let n = x.len();
        let (mut coarse, mut fine) = (vec![0i8; n * d], vec![0i8; n * d]);
        let mut scales = vec![(0f32, 0f32); n];
        let mut residuals = vec![(0f64, 0f64); n];
        // One level: rounds v on a grid of max|v| / 127 into q, leaves v - s q in v; gives s.
        fn level(v: &mut [f64], q: &mut [i8]) -> f32 {
            let m = v.iter().fold(0f64, |m, a| m.max(a.abs()));
            let s = (m / 127.0) as f32;
            if s > 0.0 && s.is_finite() {
                let inv = 1.0 / s as f64;
                for (a, q) in v.iter_mut().zip(q.iter_mut()) {
                    // Any rounding will do (the residual is kept exactly): to nearest by the
                    // 1.5 * 2^52 trick, which vectorises (f64::round is a libm call here).
                    const SHIFT: f64 = 6_755_399_441_055_744.0;
                    let r = ((*a * inv + SHIFT) - SHIFT).clamp(-127.0, 127.0);
                    // SAFETY: r is an integer in [-127, 127].
                    *q = unsafe { r.to_int_unchecked::<i8>() };
                    *a -= s as f64 * r;
                }
                s
            } else {
                q.fill(0);
                0.0
            }
        }
        let up = |v: &[f64]| v.iter().map(|a| a * a).sum::<f64>().sqrt() * (1.0 + 1e-12) + 1e-15;
        coarse
            .par_chunks_mut(d.max(1))
            .zip(fine.par_chunks_mut(d.max(1)))
            .zip(scales.par_iter_mut().zip(residuals.par_iter_mut()))
            .enumerate()
            .with_min_len(256)
            .for_each_init(
                || vec![0f64; d],
                |y, (i, ((q1, q2), (scale, residual)))| {
                    // y = x / |x| to within an ulp, which the residual bounds absorb (1e-15).
                    let inv = if norms[i] > 0.0 { 1.0 / norms[i] } else { 0.0 };
                    for (a, v) in y.iter_mut().zip(&x[i]) {
                        *a = *v as f64 * inv;
                    }
                    let s1 = level(y, q1);
                    let e1 = up(y);
                    let s2 = level(y, q2);
                    *scale = (s1, s2);
                    *residual = (e1, up(y));
                },
            );
        let (d32, d64) = (d as f64 / (1u64 << 24) as f64, d as f64 / (1u64 << 53) as f64);
        let gamma = if d32 >= 0.5 { f64::INFINITY } else { d32 / (1.0 - d32) };
        Self {
            d,
            coarse,
            fine,
            scales,
            residuals,
            gamma: gamma + d64 / (1.0 - d64),
            absolute: Tolerance::new(d).absolute,
            qdot: fast_dot_i8(),
        }
    }

    /// Whether point i's k-means++ distance `dist` certainly stays when centre `c` (norm
    /// `c_norm`) joins, deciding from the first byte and, where that is not enough, the second.
    #[inline]
    fn stays(&self, i: usize, norm: f64, c: &[f32], c_norm: f64, dist: f64) -> bool {
        let (s1, s2) = self.scales[i];
        let (e1, e2) = self.residuals[i];
        let (row, scale) = (i * self.d..(i + 1) * self.d, norm * c_norm * 1.01);
        let slack = self.absolute * 256.0 * (1.0 + norm);
        let first = norm * s1 as f64 * (self.qdot)(&self.coarse[row.clone()], c) as f64;
        if 1.0 - first - (scale * (e1 + self.gamma * (1.0 + e1)) + slack) >= dist {
            return true;
        }
        let second = first + norm * s2 as f64 * (self.qdot)(&self.fine[row], c) as f64;
        1.0 - second - (scale * (e2 + self.gamma * (2.0 + 2.0 * e1 + e2)) + slack) >= dist
    }
}

/// The reference's nearest centroid of every row (first largest `dot`), from
/// f32 scores X.C^T computed by SGEMM in parallel row blocks; rows whose best centroid the
/// scores cannot settle are decided by `dot`. The value is the winner's f32 score, not the
/// reference's (`worst_fitting` recomputes what it needs).
fn assign(x: &[Vec<f32>], d: usize, norms: &[f64], centroids: &[f32], k: usize, tol: Tolerance) -> Vec<(usize, f32)> {
    let cmax = centroids.chunks(d.max(1)).map(|c| dot(c, c).sqrt()).fold(0.0, f64::max);
    let mut out = vec![(0usize, 0f32); x.len()];
    out.par_chunks_mut(ASSIGN_BLOCK).enumerate().for_each_init(
        || (Vec::new(), Vec::new()),
        |(rows, scores), (block, slots)| {
            let r0 = block * ASSIGN_BLOCK;
            let m = slots.len();
            gather(x, r0..r0 + m, rows);
            scores.resize(m * k, 0.0);
            gemm_abt(m, k, d, rows, centroids, scores);
            for (r, slot) in slots.iter_mut().enumerate() {
                let i = r0 + r;
                let row = &scores[r * k..(r + 1) * k];
                let (mut best, mut arg) = (f32::NEG_INFINITY, 0);
                for (c, s) in row.iter().enumerate() {
                    if *s > best {
                        best = *s;
                        arg = c;
                    }
                }
                let threshold = best as f64 - 2.0 * tol.pair(norms[i], cmax);
                if row.iter().filter(|s| **s as f64 >= threshold).nth(1).is_some() {
                    // Two or more centroids within reach of the best: the reference's first largest
                    // `dot` among them (the others are certainly smaller).
                    let mut exact = (0, f64::NEG_INFINITY);
                    for (c, s) in row.iter().enumerate() {
                        if *s as f64 >= threshold {
                            let v = dot(&x[i], &centroids[c * d..(c + 1) * d]);
                            if v > exact.1 {
                                exact = (c, v);
                            }
                        }
                    }
                    arg = exact.0;
                }
                *slot = (arg, row[arg]);
            }
        },
    );
    out
}

/// The reference's choice of the point that fits its cluster worst (the first smallest `dot` to
/// its centroid), from the f32 estimates, with `dot` for every point that might be it.
fn worst_fitting(
    x: &[Vec<f32>],
    d: usize,
    norms: &[f64],
    centroids: &[f32],
    nearest: &[(usize, f32)],
    tol: Tolerance,
) -> usize {
    let k = nearest.iter().map(|(c, _)| c + 1).max().unwrap_or(0);
    let cnorms: Vec<f64> = (0..k).map(|c| &centroids[c * d..(c + 1) * d]).map(|c| dot(c, c).sqrt()).collect();
    let err = |i: usize| tol.pair(norms[i], cnorms[nearest[i].0]);
    let ceiling = (0..x.len()).map(|i| nearest[i].1 as f64 + err(i)).fold(f64::INFINITY, f64::min);
    (0..x.len())
        .filter(|i| nearest[*i].1 as f64 - err(*i) <= ceiling)
        .map(|i| (i, dot(&x[i], &centroids[nearest[i].0 * d..(nearest[i].0 + 1) * d])))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(i, _)| i)
        .unwrap_or(0)
}

/// Spherical k-means on unit vectors: k-means++ seeding (distance 1 - cos), Lloyd iterations
/// assigning by largest inner product (in parallel) and re-normalising centroids, until no
/// assignment changes. `k` is clamped to the number of points; an emptied cluster is moved to
/// the point farthest from its centroid.
///
/// Inner products come from blocked f32 SGEMM (assignment) and vectorised passes over a
/// quantised copy of the rows (seeding, see `Screen`), parallel with rayon; decisions they
/// cannot settle are taken with f64 dot products, so the result is the same as comparing every
/// pair in f64 (see the note above `dot`). The seeding costs k passes over the data, the
/// iterations one k x n x d SGEMM each.
pub fn spherical_kmeans(x: &[Vec<f32>], k: usize, iterations: usize, seed: u64) -> Clustering {
    spherical_kmeans_with_stats(x, k, iterations, seed).0
}

/// Where `spherical_kmeans` spent its time, for benchmarks.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct KmeansStats {
    /// k-means++ seeding, seconds
    pub seeding_seconds: f64,
    /// the Lloyd iterations, seconds
    pub lloyd_seconds: f64,
    /// Lloyd iterations run (fewer than asked when the assignment stopped changing); None when
    /// the input went to the pairwise reference (ragged, non-finite or huge rows)
    pub iterations_run: Option<usize>,
}

/// `spherical_kmeans`, with timings and the number of Lloyd iterations it ran.
pub fn spherical_kmeans_with_stats(
    x: &[Vec<f32>],
    k: usize,
    iterations: usize,
    seed: u64,
) -> (Clustering, KmeansStats) {
    let start = std::time::Instant::now();
    let mut stats = KmeansStats::default();
    let n = x.len();
    if n == 0 {
        return (Clustering { assignment: vec![], centroids: vec![] }, stats);
    }
    let (Some(d), Some(norms)) = (uniform_width(x), finite_norms(x)) else {
        let c = reference::spherical_kmeans(x, k, iterations, seed);
        stats.lloyd_seconds = start.elapsed().as_secs_f64();
        return (c, stats);
    };
    let k = k.min(n).max(1);
    let tol = Tolerance::new(d);
    let mut rng = SplitMix64::new(seed);

    // k-means++ seeding. Each new centre is one vectorised pass over the points (`Screen`); a
    // point's distance is recomputed with `dot` only where the estimate says it might drop, so
    // the distances, and with them the seeded picks, are the reference's.
    let first = rng.below(n);
    let mut centroids: Vec<f32> = Vec::with_capacity(k * d);
    centroids.extend_from_slice(&x[first]);
    let mut distance: Vec<f64> = x.par_iter().with_min_len(256).map(|p| (1.0 - dot(p, &x[first])).max(0.0)).collect();
    let screen = Screen::new(x, d, &norms, k);
    for _ in 1..k {
        let total: f64 = distance.iter().map(|d| d * d).sum();
        let pick = if total <= 0.0 {
            rng.below(n)
        } else {
            let mut target = rng.next_f64() * total;
            distance
                .iter()
                .position(|d| {
                    target -= d * d;
                    target < 0.0
                })
                .unwrap_or(n - 1)
        };
        let c = &x[pick];
        let c_norm = norms[pick];
        // A point whose distance certainly stays is left as it is; the others get `dot`.
        let refine = |dist: &mut f64, p: &[f32]| *dist = dist.min((1.0 - dot(p, c)).max(0.0));
        match &screen {
            Screen::Single(fdot) => {
                distance.par_iter_mut().zip(x.par_iter().zip(norms.par_iter())).with_min_len(1024).for_each(
                    |(dist, (p, norm))| {
                        if *dist > 0.0 {
                            let stays = 1.0 - fdot(p, c) as f64 - tol.pair(*norm, c_norm) >= *dist;
                            if !stays {
                                refine(dist, p);
                            }
                        }
                    },
                )
            }
            Screen::Quantized(rows) => {
                distance.par_iter_mut().zip(norms.par_iter()).enumerate().with_min_len(1024).for_each(
                    |(i, (dist, norm))| {
                        if *dist > 0.0 && !rows.stays(i, *norm, c, c_norm, *dist) {
                            refine(dist, &x[i]);
                        }
                    },
                )
            }
        }
        centroids.extend_from_slice(c);
    }

    drop(screen);
    stats.seeding_seconds = start.elapsed().as_secs_f64();
    let mut run = 0;
    let mut assignment = vec![usize::MAX; n];
    for _ in 0..iterations.max(1) {
        run += 1;
        let nearest_now = assign(x, d, &norms, &centroids, k, tol);
        let changed = nearest_now.iter().zip(&assignment).any(|((c, _), a)| c != a);
        assignment = nearest_now.iter().map(|(c, _)| *c).collect();
        let mut members: Vec<Vec<usize>> = vec![Vec::new(); k];
        for (i, c) in assignment.iter().enumerate() {
            members[*c].push(i);
        }
        // Each centroid sums its members in index order, as the reference does.
        let updated: Vec<Option<Vec<f32>>> = members
            .par_iter()
            .map(|m| {
                if m.is_empty() {
                    return None;
                }
                let mut sum = vec![0f64; d];
                for i in m {
                    sum.iter_mut().zip(&x[*i]).for_each(|(s, v)| *s += *v as f64);
                }
                let mut c: Vec<f32> = sum.iter().map(|s| *s as f32).collect();
                normalize(&mut c);
                Some(c)
            })
            .collect();
        // An empty cluster takes the point that fits its own cluster worst (by the old centroids).
        let worst =
            updated.iter().any(Option::is_none).then(|| worst_fitting(x, d, &norms, &centroids, &nearest_now, tol));
        for (c, new) in updated.into_iter().enumerate() {
            let new = new.as_deref().unwrap_or_else(|| &x[worst.unwrap_or(0)]);
            centroids[c * d..(c + 1) * d].copy_from_slice(new);
        }
        if !changed {
            break;
        }
    }
    let centroids = if d == 0 { vec![Vec::new(); k] } else { centroids.chunks(d).map(<[f32]>::to_vec).collect() };
    stats.iterations_run = Some(run);
    stats.lloyd_seconds = start.elapsed().as_secs_f64() - stats.seeding_seconds;
    (Clustering { assignment, centroids }, stats)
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

fn shuffled_members(clustering: &Clustering, seed: u64) -> Vec<Vec<usize>> {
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
    members
}

/// Orders each cluster by a seeded shuffle (the reference's `random` ordering) and compares
/// every member with the members before it.
///
/// Each cluster's Gram matrix comes from f32 SGEMM in tiles of at most 256 x 1024 (clusters in
/// parallel, and the row blocks of a large cluster too), with a running maximum over the strictly
/// lower triangle; the winner and its value are settled with f64 dot products, so the result is
/// the reference's (see the note above `dot`).
pub fn max_similarity_to_earlier(x: &[Vec<f32>], clustering: &Clustering, seed: u64) -> Vec<Similarity> {
    max_similarity_gathering(x, clustering, seed, GATHER_CAP)
}

/// `max_similarity_to_earlier`, gathering a cluster whole only up to `gather_cap` floats.
fn max_similarity_gathering(x: &[Vec<f32>], clustering: &Clustering, seed: u64, gather_cap: usize) -> Vec<Similarity> {
    let (Some(d), Some(norms)) = (uniform_width(x), finite_norms(x)) else {
        return reference::max_similarity_to_earlier(x, clustering, seed);
    };
    let tol = Tolerance::new(d);
    let members = shuffled_members(clustering, seed);
    let per_cluster: Vec<Vec<(usize, Similarity)>> =
        members.par_iter().map(|order| cluster_similarities(x, d, &norms, tol, order, gather_cap)).collect();
    let mut out = vec![Similarity { max_sim: f64::NAN, most_similar: None }; x.len()];
    for (i, s) in per_cluster.into_iter().flatten() {
        out[i] = s;
    }
    out
}

/// The running maximum of one member's row of the Gram matrix: the best f32 estimate so far and
/// every earlier member whose estimate was within reach of the best when it was seen.
struct RowBest {
    best: f32,
    reach: f64,
    candidates: Vec<(u32, f32)>,
}

impl RowBest {
    fn new(reach: f64) -> Self {
        Self { best: f32::NEG_INFINITY, reach, candidates: Vec::new() }
    }

    #[inline]
    fn scan(&mut self, first: usize, values: &[f32]) {
        let mut threshold = self.best as f64 - self.reach;
        for (j, v) in values.iter().enumerate() {
            if *v as f64 >= threshold {
                if *v > self.best {
                    self.best = *v;
                    threshold = self.best as f64 - self.reach;
                }
                self.candidates.push(((first + j) as u32, *v));
            }
        }
    }
}

fn cluster_similarities(
    x: &[Vec<f32>],
    d: usize,
    norms: &[f64],
    tol: Tolerance,
    order: &[usize],
    gather_cap: usize,
) -> Vec<(usize, Similarity)> {
    let m = order.len();
    match m {
        0 => return vec![],
        1 => return vec![(order[0], Similarity { max_sim: f64::NAN, most_similar: None })],
        _ => {}
    }
    let max_norm = order.iter().map(|i| norms[*i]).fold(0.0, f64::max);
    let whole = (m * d <= gather_cap).then(|| {
        let mut rows = Vec::with_capacity(m * d);
        gather(x, order.iter().copied(), &mut rows);
        rows
    });
    let row_block = |r0: usize| -> Vec<(usize, Similarity)> {
        let r1 = (r0 + ROW_BLOCK).min(m);
        let rb = r1 - r0;
        let mut own = Vec::new();
        let a: &[f32] = match &whole {
            Some(rows) => &rows[r0 * d..r1 * d],
            None => {
                gather(x, order[r0..r1].iter().copied(), &mut own);
                &own
            }
        };
        let mut best: Vec<RowBest> =
            (r0..r1).map(|p| RowBest::new(2.0 * tol.pair(norms[order[p]], max_norm))).collect();
        let (mut other, mut tile) = (Vec::new(), Vec::new());
        // Earlier members only: columns [0, r1), and in each row p only those before p.
        for c0 in (0..r1.max(1) - 1).step_by(COL_BLOCK) {
            let c1 = (c0 + COL_BLOCK).min(r1 - 1);
            let cb = c1 - c0;
            let b: &[f32] = match &whole {
                Some(rows) => &rows[c0 * d..c1 * d],
                None => {
                    gather(x, order[c0..c1].iter().copied(), &mut other);
                    &other
                }
            };
            tile.resize(rb * cb, 0.0);
            gemm_abt(rb, cb, d, a, b, &mut tile);
            for (r, row_best) in best.iter_mut().enumerate() {
                let p = r0 + r;
                let end = p.min(c1);
                if end > c0 {
                    row_best.scan(c0, &tile[r * cb..r * cb + (end - c0)]);
                }
            }
        }
        best.into_iter()
            .enumerate()
            .map(|(r, row_best)| {
                let p = r0 + r;
                let i = order[p];
                if p == 0 {
                    return (i, Similarity { max_sim: 0.0, most_similar: None });
                }
                let threshold = row_best.best as f64 - row_best.reach;
                // The reference's fold over the earlier members (first largest `dot`), restricted
                // to those that can be it; the rest are certainly smaller.
                let mut winner: Option<(usize, f64)> = None;
                for (j, v) in &row_best.candidates {
                    if *v as f64 >= threshold {
                        let e = order[*j as usize];
                        let s = dot(&x[i], &x[e]);
                        winner = match winner {
                            Some(w) if w.1 >= s => Some(w),
                            _ => Some((e, s)),
                        };
                    }
                }
                let (e, s) = winner.expect("a finite row has a largest earlier similarity");
                (i, Similarity { max_sim: s.max(0.0), most_similar: Some(e) })
            })
            .collect()
    };
    if m <= ROW_BLOCK {
        row_block(0)
    } else {
        (0..m).step_by(ROW_BLOCK).collect::<Vec<_>>().into_par_iter().flat_map_iter(row_block).collect()
    }
}

/// The straightforward implementation: every pair's dot product on its own, in f64. The fast
/// paths above reproduce it; it still serves ragged or non-finite input, and the tests.
mod reference {
    use super::*;

    fn nearest(x: &[f32], centroids: &[Vec<f32>]) -> (usize, f64) {
        centroids
            .iter()
            .enumerate()
            .map(|(c, centroid)| (c, dot(x, centroid)))
            .fold((0, f64::NEG_INFINITY), |best, cur| if cur.1 > best.1 { cur } else { best })
    }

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
                weights
                    .iter()
                    .position(|w| {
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

    pub fn max_similarity_to_earlier(x: &[Vec<f32>], clustering: &Clustering, seed: u64) -> Vec<Similarity> {
        let members = shuffled_members(clustering, seed);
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
                        let best = order[..pos].iter().map(|&e| (e, dot(&x[i], &x[e]))).fold(
                            None,
                            |best: Option<(usize, f64)>, cur| match best {
                                Some(b) if b.1 >= cur.1 => Some(b),
                                _ => Some(cur),
                            },
                        );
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
        let Err(Error::Weights(sum)) = joint_features(&[(&images, 0.7), (&actions, 0.2)]) else {
            panic!("weights that do not sum to 1 must be refused")
        };
        assert_eq!(sum, 0.8999999999999999);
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

    /// The brief's criterion: the same assignment, or where a point's two centroids tie within
    /// 1e-6 (by the reference's f64 dot), an equally near one; max_sim within 1e-5.
    fn assert_equivalent(
        z: &[Vec<f32>],
        fast: &Clustering,
        slow: &Clustering,
        fast_sims: &[Similarity],
        slow_sims: &[Similarity],
        what: &str,
    ) {
        assert_eq!(fast.assignment.len(), slow.assignment.len(), "{what}");
        for (i, (a, b)) in fast.assignment.iter().zip(&slow.assignment).enumerate() {
            if a != b {
                let (da, db) = (dot(&z[i], &slow.centroids[*a]), dot(&z[i], &slow.centroids[*b]));
                assert!((da - db).abs() <= 1e-6, "{what}: point {i}: centroid {a} ({da}) vs {b} ({db})");
            }
        }
        for (i, (f, s)) in fast_sims.iter().zip(slow_sims).enumerate() {
            assert_eq!(f.max_sim.is_nan(), s.max_sim.is_nan(), "{what}: point {i}");
            if !f.max_sim.is_nan() {
                assert!((f.max_sim - s.max_sim).abs() <= 1e-5, "{what}: point {i}: {} vs {}", f.max_sim, s.max_sim);
            }
        }
    }

    fn same_bits(a: &[Similarity], b: &[Similarity]) -> bool {
        a.iter().zip(b).all(|(x, y)| x.max_sim.to_bits() == y.max_sim.to_bits() && x.most_similar == y.most_similar)
            && a.len() == b.len()
    }

    /// Unit vectors around a few centres, with exact copies (ties in the Gram matrix).
    fn clustered(n: usize, dim: usize, centres: usize, noise: f64, seed: u64) -> Vec<Vec<f32>> {
        let mut rng = SplitMix64::new(seed);
        let mut normal = move || {
            let (u, v) = (rng.next_f64().max(1e-300), rng.next_f64());
            (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
        };
        let centre: Vec<Vec<f64>> = (0..centres).map(|_| (0..dim).map(|_| normal()).collect()).collect();
        let mut out: Vec<Vec<f32>> = Vec::with_capacity(n);
        for i in 0..n {
            if i % 7 == 3 {
                out.push(out[i / 2].clone());
                continue;
            }
            let c = &centre[i % centres];
            let mut v: Vec<f32> = c.iter().map(|x| (x + noise * normal()) as f32).collect();
            normalize(&mut v);
            out.push(v);
        }
        out
    }

    /// normalize(b + 1e-4 r_i) for one random b: pairwise dots differ from 1 by about 1e-8.
    fn near_identical(n: usize, dim: usize, seed: u64) -> Vec<Vec<f32>> {
        let mut rng = SplitMix64::new(seed);
        let base: Vec<f64> = (0..dim).map(|_| rng.next_f64() - 0.5).collect();
        (0..n)
            .map(|_| {
                let mut v: Vec<f32> = base.iter().map(|b| (b + 1e-4 * (rng.next_f64() - 0.5)) as f32).collect();
                normalize(&mut v);
                v
            })
            .collect()
    }

    #[test]
    fn screens_never_keep_a_distance_that_drops() {
        // For every pair, a current distance just above the exact new one must not be kept.
        for (z, what) in [(clustered(300, 64, 10, 0.5, 30), "unit"), (near_identical(200, 40, 31), "near-identical")] {
            let scaled: Vec<Vec<f32>> =
                z.iter().enumerate().map(|(i, r)| r.iter().map(|v| v * (0.01 + i as f32 * 0.37)).collect()).collect();
            for (x, what) in [(z, what), (scaled, "scaled")] {
                let d = x[0].len();
                let norms = finite_norms(&x).unwrap();
                let tol = Tolerance::new(d);
                let q = Quantized::new(&x, d, &norms);
                let fdot = fast_dot();
                for i in 0..x.len() {
                    for j in (0..x.len()).step_by(7) {
                        let exact = (1.0 - dot(&x[i], &x[j])).max(0.0);
                        for delta in [1e-12, 1e-9, 1e-7, 1e-5, 1e-3] {
                            let dist = exact + delta;
                            assert!(!q.stays(i, norms[i], &x[j], norms[j], dist), "{what}: quantised, {i} {j} {delta}");
                            assert!(
                                1.0 - fdot(&x[i], &x[j]) as f64 - tol.pair(norms[i], norms[j]) < dist,
                                "{what}: f32, {i} {j} {delta}"
                            );
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn fast_paths_match_the_pairwise_reference() {
        let cases: Vec<(&str, Vec<Vec<f32>>, usize, usize)> = vec![
            ("random 88-d joint features", features(&random_vectors(600, 32, 11), &random_vectors(600, 56, 12)), 9, 30),
            ("random, k near n", features(&random_vectors(120, 16, 13), &random_vectors(120, 8, 14)), 100, 10),
            ("clustered 64-d with copies", clustered(900, 64, 12, 0.3, 15), 12, 50),
            ("clustered, fewer k than groups", clustered(700, 40, 30, 0.5, 16), 7, 20),
            ("one cluster over several Gram tiles", clustered(1300, 12, 3, 1.0, 17), 1, 5),
            ("odd width, two iterations", features(&random_vectors(333, 5, 18), &random_vectors(333, 2, 19)), 17, 2),
            // k >= 64: the seeding screens with the quantised copy, on unit and on scaled rows.
            ("clustered 48-d, k = 70", clustered(2000, 48, 90, 0.4, 23), 70, 8),
            (
                "scaled rows, k = 64",
                clustered(800, 20, 40, 0.6, 24)
                    .into_iter()
                    .enumerate()
                    .map(|(i, r)| r.iter().map(|v| v * (0.05 + (i % 13) as f32 * 1.7)).collect())
                    .collect(),
                64,
                6,
            ),
            // Near-identical points: every similarity and every centroid score within f32's
            // resolution of the others, so only the f64 tie-breaks decide.
            ("near-identical points, k = 3", near_identical(400, 32, 25), 3, 10),
            ("near-identical points, k = 70", near_identical(300, 24, 26), 70, 4),
            // More clusters than distinct points: tied centroids and emptied clusters.
            ("empty rows", vec![Vec::new(); 70], 65, 3),
            (
                "12 distinct points, 5 copies each",
                std::iter::repeat_n(features(&random_vectors(12, 8, 21), &random_vectors(12, 4, 22)), 5)
                    .flatten()
                    .collect(),
                20,
                10,
            ),
        ];
        for (what, z, k, iterations) in &cases {
            for seed in [0u64, 7] {
                let fast = spherical_kmeans(z, *k, *iterations, seed);
                let slow = reference::spherical_kmeans(z, *k, *iterations, seed);
                let fast_sims = max_similarity_to_earlier(z, &slow, seed);
                let slow_sims = reference::max_similarity_to_earlier(z, &slow, seed);
                assert_equivalent(z, &fast, &slow, &fast_sims, &slow_sims, what);
                // Stronger, and what the design promises: the reference's results bit for bit.
                assert_eq!(fast, slow, "{what}, seed {seed}");
                assert!(same_bits(&fast_sims, &slow_sims), "{what}, seed {seed}");
                // Tile-by-tile gathering of a large cluster gives the same.
                assert!(same_bits(&max_similarity_gathering(z, &slow, seed, 64), &slow_sims), "{what}, seed {seed}");
            }
        }
        // Ragged or non-finite input goes to the reference.
        let mut odd = random_vectors(20, 6, 20);
        odd[3][2] = f32::NAN;
        let c = spherical_kmeans(&odd, 3, 5, 1);
        assert_eq!(c.assignment, reference::spherical_kmeans(&odd, 3, 5, 1).assignment);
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
