//! Dataset statistics computed the way LeRobot computes them, so that the `stats.json`,
//! `episodes_stats.jsonl` and v3 `stats/*` columns we write hold the numbers lerobot itself would
//! write for the same data.
//!
//! Reference: `src/lerobot/datasets/compute_stats.py` of huggingface/lerobot at tag v0.4.4 (the
//! same file from v0.4.0 to v0.5.0; v0.5.1 only adds relative-action stats). What it does:
//!
//! * **Numeric features** go through one `RunningQuantileStats.update` with the whole episode:
//!   `mean = np.mean(x)`, `std = sqrt(max(0, np.mean(x**2) - mean**2))` (the population std, but
//!   one-pass, not `np.std`), in the column's dtype, so float32 features are reduced in float32. A
//!   feature of shape `(a, b)` is reduced over all but its last axis (`batch.reshape(-1,
//!   shape[-1])`): its stats have shape `[b]` while `count` stays the number of steps. With fewer
//!   than 2 steps lerobot uses `np.std` (0) and sets every quantile to the mean.
//! * **Quantiles** q01 q10 q50 q90 q99 are not `np.quantile`: each element gets a 5000-bin
//!   histogram over `[min - 1e-10, max + 1e-10]`, and a quantile is interpolated linearly inside
//!   the bin where the cumulative count reaches `q * n`; when that is the first bin the result is
//!   its lower edge, `min - 1e-10`.
//! * **Images and videos**: `sample_indices` keeps `max(min(n, 100), min(int(n**0.75), 10000))`
//!   frames at `np.round(np.linspace(0, n - 1, k))`; a frame with `max(h, w) >= 300` is strided by
//!   `int(longer_side / 150)` in both axes (the width counts as longer only when strictly longer);
//!   the pixels of all kept frames go through the same running stats per channel; every value
//!   except `count` is then divided by 255, with shape `[C, 1, 1]`; `count` is the number of frames.
//! * **Aggregation** (`aggregate_feature_stats`): min of mins, max of maxes, count-weighted mean,
//!   pooled variance `Σ cᵢ (σᵢ² + (μᵢ − μ)²) / Σ cᵢ`, count-weighted mean of each quantile.
//!
//! Why two image functions: v0.4.0 – v0.5.1 square uint8 pixels in uint8 (`batch**2` wraps modulo
//! 256), so their image std is 0 for nearly every camera and wrong for the rest (which goes
//! unnoticed because training replaces camera stats with ImageNet's by default). v0.6.0 (PR #3697)
//! promotes each batch to float32 first. [`image_stats`] reproduces v0.6.x, so what we write is
//! usable; [`image_stats_v04`] reproduces v0.4.4, to compare with files it wrote. Numeric stats
//! are the same in both (the promotion only turns integer columns into float64, changing no value,
//! though lerobot then writes integer min/max as `0.0` rather than `0`).
//!
//! Other versions: after v0.6.1 (PR #3804, in no release yet) aggregation keeps the min of the
//! lower quantiles (q ≤ 50) and the max of the upper ones instead of their weighted mean;
//! [`aggregate`] follows v0.4.x – v0.6.1. Before v0.4.0 (v2.x datasets) stats were plain
//! `np.min/max/mean/std`, without quantiles; that std is two-pass, which differs from ours by
//! rounding only (1e-6 relative at worst in float32).
//!
//! Precision: numpy sums a single-column reduction pairwise and a multi-column one row by row.
//! This module does the same in the same type, so [`numeric_stats`] (float64 and integer columns)
//! and [`numeric_stats_f32`] (float32 columns) give lerobot's bits. That matters for float32: the
//! one-pass std loses up to ~1e-3 relative to cancellation there, so an f64 computation, though
//! more accurate, would visibly differ from lerobot's file. [`aggregate`] works in f64, as lerobot
//! does when it aggregates loaded stats; when it aggregates in memory it squares a float32 std in
//! float32 first (about 1e-8 relative).

use std::ops::{Add, Div, Mul, Sub};

use rayon::prelude::*;
use scizor_episode::{DType, NumericColumn};
use serde_json::{Map, Number, Value};

const QUANTILE_LEVELS: [f64; 5] = [0.01, 0.10, 0.50, 0.90, 0.99];
const QUANTILE_KEYS: [&str; 5] = ["q01", "q10", "q50", "q90", "q99"];
const NUM_BINS: usize = 5000;
/// `estimate_num_samples` defaults.
const MIN_SAMPLES: usize = 100;
const MAX_SAMPLES: usize = 10_000;
const SAMPLE_POWER: f64 = 0.75;
/// `auto_downsample_height_width` defaults.
const DOWNSAMPLE_TARGET: usize = 150;
const DOWNSAMPLE_THRESHOLD: usize = 300;
/// Deeper JSON than any stats shape, refused rather than recursed into.
const MAX_JSON_DEPTH: usize = 32;

/// Stats of one feature: every vector has `shape.iter().product()` elements (numeric: the
/// feature's step shape, e.g. [6] or [1]; image: [C,1,1]).
///
/// Vectors of an episode without data are NaN, with `count` 0: lerobot has no value for them
/// (it raises), and NaN keeps them from passing for real numbers.
#[derive(Clone, Debug, PartialEq)]
pub struct FeatureStats {
    pub shape: Vec<usize>,
    pub min: Vec<f64>,
    pub max: Vec<f64>,
    pub mean: Vec<f64>,
    pub std: Vec<f64>,
    /// Steps for numeric features, sampled frames for images; 0 where the file had none (v2.0).
    pub count: u64,
    /// `None` for stats written before lerobot v0.4 (v2.x datasets and conversions from them).
    pub quantiles: Option<Quantiles>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Quantiles {
    pub q01: Vec<f64>,
    pub q10: Vec<f64>,
    pub q50: Vec<f64>,
    pub q90: Vec<f64>,
    pub q99: Vec<f64>,
}

impl Quantiles {
    fn from_levels([q01, q10, q50, q90, q99]: [Vec<f64>; 5]) -> Self {
        Quantiles { q01, q10, q50, q90, q99 }
    }

    fn levels(&self) -> [&Vec<f64>; 5] {
        [&self.q01, &self.q10, &self.q50, &self.q90, &self.q99]
    }
}

/// The float type numpy reduces in: lerobot keeps a float32 column in float32.
trait Real:
    Copy + PartialOrd + Send + Sync + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Div<Output = Self>
{
    const ZERO: Self;
    const ONE: Self;
    /// lerobot's `1e-10` histogram padding: numpy casts a Python float to the array's type.
    const PAD: Self;
    fn from_f64(x: f64) -> Self;
    fn to_f64(self) -> f64;
    fn sqrt(self) -> Self;
    fn is_nan(self) -> bool;
}

macro_rules! real {
    ($t:ty) => {
        impl Real for $t {
            const ZERO: Self = 0.0;
            const ONE: Self = 1.0;
            const PAD: Self = 1e-10;
            fn from_f64(x: f64) -> Self {
                x as $t
            }
            fn to_f64(self) -> f64 {
                self as f64
            }
            fn sqrt(self) -> Self {
                <$t>::sqrt(self)
            }
            fn is_nan(self) -> bool {
                <$t>::is_nan(self)
            }
        }
    };
}
real!(f32);
real!(f64);

/// Per-element result of one reduction, widened to f64 as `ndarray.tolist()` does.
#[derive(Clone, Copy)]
struct Reduced {
    min: f64,
    max: f64,
    mean: f64,
    std: f64,
    quantiles: [f64; 5],
    /// The quantile is a bare histogram edge, of the column's type, where an interpolation is
    /// float64. numpy builds a level's array in float32 only when all its elements are edges, and
    /// lerobot v0.6 divides image stats by 255 in the array's type.
    edge: [bool; 5],
}

impl Reduced {
    /// `_compute_basic_stats`, lerobot's path for fewer than 2 values.
    fn single(x: f64) -> Self {
        Reduced { min: x, max: x, mean: x, std: 0.0, quantiles: [x; 5], edge: [false; 5] }
    }

    fn map(self, f: impl Fn(f64) -> f64) -> Self {
        Reduced {
            min: f(self.min),
            max: f(self.max),
            mean: f(self.mean),
            std: f(self.std),
            quantiles: self.quantiles.map(f),
            edge: self.edge,
        }
    }
}

/// Stats of a numeric feature over one episode, for float64 and integer columns (integers up to
/// 2^53 are exact in f64). values: n_steps * step_len, row-major; reduces over time per element.
///
/// # Panics
/// If `values.len()` is not a multiple of the step length.
pub fn numeric_stats(values: &[f64], step_shape: &[usize]) -> FeatureStats {
    numeric(values, step_shape)
}

/// [`numeric_stats`] for float32 columns, reduced in float32 as lerobot does.
///
/// # Panics
/// If `values.len()` is not a multiple of the step length.
pub fn numeric_stats_f32(values: &[f32], step_shape: &[usize]) -> FeatureStats {
    numeric(values, step_shape)
}

fn numeric<T: Real>(values: &[T], step_shape: &[usize]) -> FeatureStats {
    let step_len: usize = step_shape.iter().product();
    let width = step_shape.last().copied().unwrap_or(1);
    if step_len == 0 {
        return undefined(vec![width]);
    }
    assert!(
        values.len() % step_len == 0,
        "numeric_stats: {} values do not split into steps of shape {step_shape:?}",
        values.len()
    );
    let steps = values.len() / step_len;
    if steps == 0 {
        return undefined(vec![width]);
    }
    if steps == 1 {
        let shape = if step_shape.is_empty() { vec![1] } else { step_shape.to_vec() };
        let per_element = values.iter().map(|x| Reduced::single(x.to_f64())).collect();
        return assemble(shape, 1, per_element);
    }
    let per_element = (0..width)
        .into_par_iter()
        .map(|j| {
            let column: Vec<T> = values.iter().skip(j).step_by(width).copied().collect();
            reduce_column(&column, width == 1)
        })
        .collect();
    assemble(vec![width], steps as u64, per_element)
}

/// `RunningQuantileStats.update` + `get_statistics` over one column of at least 2 values.
fn reduce_column<T: Real>(column: &[T], pairwise: bool) -> Reduced {
    let (sum, sum_sq) = if pairwise {
        (pairwise_sum(column, |x| x), pairwise_sum(column, |x| x * x))
    } else {
        column.iter().fold((T::ZERO, T::ZERO), |(s, q), &x| (s + x, q + x * x))
    };
    let (min, max) = column.iter().skip(1).fold((column[0], column[0]), |(lo, hi), &x| (np_min(lo, x), np_max(hi, x)));
    finish(min, max, mean_of(sum, column.len()), mean_of(sum_sq, column.len()), column.len(), |edges, hist| {
        for &x in column {
            hist[bin_of(edges, x)] += 1;
        }
    })
}

/// The statistics of one update from its min, max, mean, mean of squares and value count; `fill`
/// adds the values to a histogram over the given bin edges.
fn finish<T: Real>(min: T, max: T, mean: T, mean_sq: T, count: usize, fill: impl FnOnce(&[T], &mut [u64])) -> Reduced {
    // lerobot folds the batch into its fresh running state, `m + (m - m) * 1`: an identity except
    // that -0.0 becomes 0.0 and an infinite mean NaN.
    #[allow(clippy::eq_op)] // `m - m` on purpose: lerobot's arithmetic, reproduced bit for bit
    let mean = mean + (mean - mean) * T::ONE;
    #[allow(clippy::eq_op)] // as above
    let mean_sq = mean_sq + (mean_sq - mean_sq) * T::ONE;
    let variance = mean_sq - mean * mean;
    let std = if variance.is_nan() || variance > T::ZERO { variance.sqrt() } else { T::ZERO };
    let quantiles = if min.is_nan() || max.is_nan() {
        [(f64::NAN, false); 5]
    } else {
        let edges = linspace(min - T::PAD, max + T::PAD, NUM_BINS + 1);
        let mut hist = vec![0u64; NUM_BINS];
        fill(&edges, &mut hist);
        histogram_quantiles(&hist, &edges, count)
    };
    Reduced {
        min: min.to_f64(),
        max: max.to_f64(),
        mean: mean.to_f64(),
        std: std.to_f64(),
        quantiles: quantiles.map(|q| q.0),
        edge: quantiles.map(|q| q.1),
    }
}

/// `np.mean`'s division: numpy divides by an integer count in float64 and casts back.
fn mean_of<T: Real>(sum: T, count: usize) -> T {
    T::from_f64(sum.to_f64() / count as f64)
}

/// `np.min`'s step: NaN wins.
fn np_min<T: Real>(a: T, b: T) -> T {
    if !a.is_nan() && (b < a || b.is_nan()) {
        b
    } else {
        a
    }
}

/// `np.max`'s step: NaN wins.
fn np_max<T: Real>(a: T, b: T) -> T {
    if !a.is_nan() && (b > a || b.is_nan()) {
        b
    } else {
        a
    }
}

/// numpy's `pairwise_sum` (8 accumulators up to 128 values, halves above), which `np.add.reduce`
/// uses when the reduced axis is contiguous, applied to `f(x)`.
fn pairwise_sum<T: Real>(a: &[T], f: impl Fn(T) -> T + Copy) -> T {
    let n = a.len();
    if n < 8 {
        a.iter().fold(T::ZERO, |s, &x| s + f(x))
    } else if n <= 128 {
        let mut r = [T::ZERO; 8];
        for (r, &x) in r.iter_mut().zip(a) {
            *r = f(x);
        }
        let whole = n - n % 8;
        for block in a[8..whole].chunks_exact(8) {
            for (r, &x) in r.iter_mut().zip(block) {
                *r = *r + f(x);
            }
        }
        let res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        a[whole..].iter().fold(res, |s, &x| s + f(x))
    } else {
        let half = n / 2;
        let half = half - half % 8;
        pairwise_sum(&a[..half], f) + pairwise_sum(&a[half..], f)
    }
}

/// `np.linspace(start, stop, num)` operation for operation, so the rounding is numpy's.
fn linspace<T: Real>(start: T, stop: T, num: usize) -> Vec<T> {
    let delta = stop - start;
    let index = |k: usize| T::from_f64(k as f64);
    let mut y: Vec<T> = if num <= 1 {
        (0..num).map(|k| index(k) * delta).collect()
    } else {
        let div = index(num - 1);
        let step = delta / div;
        if step == T::ZERO {
            (0..num).map(|k| index(k) / div * delta).collect()
        } else {
            (0..num).map(|k| index(k) * step).collect()
        }
    };
    for v in &mut y {
        *v = *v + start;
    }
    if num > 1 {
        y[num - 1] = stop;
    }
    y
}

/// The bin `np.histogram` counts `x` in: `[e_k, e_k+1)`, the last bin closed on the right.
fn bin_of<T: Real>(edges: &[T], x: T) -> usize {
    edges.partition_point(|&e| e <= x).saturating_sub(1).min(NUM_BINS - 1)
}

/// `_compute_quantiles` / `_compute_single_quantile`: interpolation within the histogram bin
/// where the cumulative count reaches `q * count`; `true` for a bare edge (see [`Reduced`]).
fn histogram_quantiles<T: Real>(hist: &[u64], edges: &[T], count: usize) -> [(f64, bool); 5] {
    let mut running = 0.0;
    let cumsum: Vec<f64> = hist
        .iter()
        .map(|&c| {
            running += c as f64;
            running
        })
        .collect();
    QUANTILE_LEVELS.map(|q| {
        let target = q * count as f64;
        let idx = cumsum.partition_point(|&c| c < target);
        if idx == 0 {
            return (edges[0].to_f64(), true);
        }
        if idx >= cumsum.len() {
            return (edges[edges.len() - 1].to_f64(), true);
        }
        let before = cumsum[idx - 1];
        let in_bin = cumsum[idx] - before;
        if in_bin == 0.0 {
            return (edges[idx].to_f64(), true);
        }
        let fraction = (target - before) / in_bin;
        (edges[idx].to_f64() + fraction * (edges[idx + 1] - edges[idx]).to_f64(), false)
    })
}

/// Indices of the frames lerobot samples for image stats of an episode of n frames
/// (`sample_indices`).
pub fn image_sample_indices(n: usize) -> Vec<usize> {
    let wanted = ((n as f64).powf(SAMPLE_POWER) as usize).min(MAX_SAMPLES);
    let samples = n.min(MIN_SAMPLES).max(wanted);
    linspace(0.0, n as f64 - 1.0, samples).into_iter().map(|x| x.round_ties_even() as usize).collect()
}

/// The stride `auto_downsample_height_width` applies to both axes.
fn downsample_step(height: usize, width: usize) -> usize {
    if height.max(width) < DOWNSAMPLE_THRESHOLD {
        1
    } else if width > height {
        width / DOWNSAMPLE_TARGET
    } else {
        height / DOWNSAMPLE_TARGET
    }
}

#[derive(Clone, Copy, PartialEq)]
enum ImageVersion {
    /// v0.4.0 – v0.5.1: uint8 batch, float64 mean, E[x²] wrapped modulo 256.
    V04,
    /// v0.6.x: batch promoted to float32 and reduced in float32.
    V06,
}

/// Image stats from already-sampled frames (see [`image_sample_indices`]): each frame RGB/HWC u8
/// of (height, width, channels); downsampled, scaled to [0,1] and reduced per channel to shape
/// [C,1,1] as lerobot v0.6.x does, count = number of frames.
///
/// # Panics
/// If a frame does not hold `height * width * channels` bytes.
pub fn image_stats(frames: &[&[u8]], height: usize, width: usize, channels: usize) -> FeatureStats {
    images(frames, height, width, channels, ImageVersion::V06)
}

/// [`image_stats`] as lerobot v0.4.0 – v0.5.1 compute it, with its wrapped-uint8 std (0 for most
/// images): only for reproducing files those versions wrote.
///
/// # Panics
/// If a frame does not hold `height * width * channels` bytes.
pub fn image_stats_v04(frames: &[&[u8]], height: usize, width: usize, channels: usize) -> FeatureStats {
    images(frames, height, width, channels, ImageVersion::V04)
}

fn images(frames: &[&[u8]], height: usize, width: usize, channels: usize, version: ImageVersion) -> FeatureStats {
    let shape = vec![channels, 1, 1];
    for (i, frame) in frames.iter().enumerate() {
        assert!(
            frame.len() == height * width * channels,
            "image_stats: frame {i} has {} bytes, not {height}x{width}x{channels}",
            frame.len()
        );
    }
    let step = downsample_step(height, width);
    let pixels = frames.len() * height.div_ceil(step) * width.div_ceil(step);
    if pixels == 0 || channels == 0 {
        return undefined(shape);
    }
    if pixels == 1 {
        // lerobot's basic path, on the uint8 values in both versions.
        let per_channel = frames[0].iter().map(|&v| Reduced::single(v as f64 / 255.0)).collect();
        return assemble(shape, 1, per_channel);
    }
    let per_channel = (0..channels)
        .into_par_iter()
        .map(|channel| {
            // The kept pixels of one channel, in numpy's order (frame, row, column).
            let values = || {
                frames.iter().flat_map(move |frame| {
                    (0..height).step_by(step).flat_map(move |y| {
                        (0..width).step_by(step).map(move |x| frame[(y * width + x) * channels + channel])
                    })
                })
            };
            reduce_channel(values, pixels, channels, version)
        })
        .collect::<Vec<_>>();
    let per_channel = match version {
        ImageVersion::V04 => per_channel.into_iter().map(|r| r.map(|x| x / 255.0)).collect(),
        ImageVersion::V06 => {
            // Stats numpy holds in float32 are divided by 255 in float32: min, max, mean, std, and
            // a quantile level whose every channel is a bare histogram edge.
            let in_f32: [bool; 5] = std::array::from_fn(|l| per_channel.iter().all(|r| r.edge[l]));
            let scale = |x: f64, f32_typed: bool| {
                if f32_typed {
                    (x as f32 / 255.0) as f64
                } else {
                    x / 255.0
                }
            };
            per_channel
                .into_iter()
                .map(|r| Reduced {
                    min: scale(r.min, true),
                    max: scale(r.max, true),
                    mean: scale(r.mean, true),
                    std: scale(r.std, true),
                    quantiles: std::array::from_fn(|l| scale(r.quantiles[l], in_f32[l])),
                    edge: r.edge,
                })
                .collect()
        }
    };
    assemble(shape, frames.len() as u64, per_channel)
}

fn reduce_channel<I: Iterator<Item = u8>>(
    values: impl Fn() -> I,
    pixels: usize,
    channels: usize,
    version: ImageVersion,
) -> Reduced {
    let mut counts = [0u64; 256];
    for v in values() {
        counts[v as usize] += 1;
    }
    let min = counts.iter().position(|&c| c > 0).unwrap_or(0);
    let max = counts.iter().rposition(|&c| c > 0).unwrap_or(0);
    match version {
        ImageVersion::V04 => {
            // Integer sums are exact in f64, whatever order numpy adds them in.
            let sum: u64 = counts.iter().enumerate().map(|(v, &c)| v as u64 * c).sum();
            let wrapped_sq: u64 = counts.iter().enumerate().map(|(v, &c)| (v * v % 256) as u64 * c).sum();
            let n = pixels as f64;
            let histogram = |edges: &[f64], hist: &mut [u64]| {
                for (v, &c) in counts.iter().enumerate().filter(|(_, &c)| c > 0) {
                    hist[bin_of(edges, v as f64)] += c;
                }
            };
            finish(min as f64, max as f64, sum as f64 / n, wrapped_sq as f64 / n, pixels, histogram)
        }
        ImageVersion::V06 => {
            let (sum, sum_sq) = if channels == 1 {
                let column: Vec<f32> = values().map(f32::from).collect();
                (pairwise_sum(&column, |x| x), pairwise_sum(&column, |x| x * x))
            } else {
                values().map(f32::from).fold((0.0, 0.0), |(s, q), x| (s + x, q + x * x))
            };
            let histogram = |edges: &[f32], hist: &mut [u64]| {
                for (v, &c) in counts.iter().enumerate().filter(|(_, &c)| c > 0) {
                    hist[bin_of(edges, v as f32)] += c;
                }
            };
            finish(min as f32, max as f32, mean_of(sum, pixels), mean_of(sum_sq, pixels), pixels, histogram)
        }
    }
}

fn assemble(shape: Vec<usize>, count: u64, per_element: Vec<Reduced>) -> FeatureStats {
    let pick = |f: fn(&Reduced) -> f64| per_element.iter().map(f).collect::<Vec<f64>>();
    let quantiles = std::array::from_fn(|i| per_element.iter().map(|r| r.quantiles[i]).collect());
    FeatureStats {
        shape,
        min: pick(|r| r.min),
        max: pick(|r| r.max),
        mean: pick(|r| r.mean),
        std: pick(|r| r.std),
        count,
        quantiles: Some(Quantiles::from_levels(quantiles)),
    }
}

fn undefined(shape: Vec<usize>) -> FeatureStats {
    let nan = vec![f64::NAN; shape.iter().product()];
    FeatureStats { shape, min: nan.clone(), max: nan.clone(), mean: nan.clone(), std: nan, count: 0, quantiles: None }
}

/// lerobot's aggregation over episodes (`aggregate_feature_stats`). Parts with `count` 0 weigh
/// nothing, min and max skip NaN (the vectors of empty parts, see [`FeatureStats`]), and
/// quantiles are kept only when every weighted part has them.
///
/// lerobot's writer folds episode by episode (`aggregate([total, episode])`), its v2.1 loader
/// aggregates all episodes at once; the results differ by rounding only.
///
/// # Panics
/// If the parts have different shapes.
pub fn aggregate(parts: &[FeatureStats]) -> FeatureStats {
    let Some(first) = parts.first() else {
        return undefined(vec![0]);
    };
    let len = first.min.len();
    for p in parts {
        let quantiles = p.quantiles.iter().flat_map(Quantiles::levels);
        assert!(
            p.shape == first.shape
                && [&p.min, &p.max, &p.mean, &p.std].into_iter().chain(quantiles).all(|v| v.len() == len),
            "aggregate: stats of shape {:?} and {:?} do not aggregate",
            first.shape,
            p.shape
        );
    }
    let weighted: Vec<&FeatureStats> = parts.iter().filter(|p| p.count > 0).collect();
    let count: u64 = weighted.iter().map(|p| p.count).sum();
    let total = count as f64;
    // numpy sums a stack of one-element stats pairwise, of longer ones part by part.
    let sum = |term: &dyn Fn(&FeatureStats) -> f64| -> f64 {
        let terms: Vec<f64> = weighted.iter().map(|p| term(p)).collect();
        if len == 1 {
            pairwise_sum(&terms, |x| x)
        } else {
            terms.iter().fold(0.0, |s, &x| s + x)
        }
    };
    let mean: Vec<f64> = (0..len).map(|i| sum(&|p| p.mean[i] * p.count as f64) / total).collect();
    let std = (0..len)
        .map(|i| {
            let variance = sum(&|p| {
                let delta = p.mean[i] - mean[i];
                (p.std[i] * p.std[i] + delta * delta) * p.count as f64
            });
            (variance / total).sqrt()
        })
        .collect();
    let extreme = |pick: fn(&FeatureStats) -> &Vec<f64>, better: fn(f64, f64) -> f64| -> Vec<f64> {
        (0..len).map(|i| parts.iter().map(|p| pick(p)[i]).fold(f64::NAN, better)).collect()
    };
    let quantiles = (!weighted.is_empty() && weighted.iter().all(|p| p.quantiles.is_some())).then(|| {
        Quantiles::from_levels(std::array::from_fn(|level| {
            (0..len)
                .map(|i| sum(&|p| p.quantiles.as_ref().map_or(0.0, |q| q.levels()[level][i]) * p.count as f64) / total)
                .collect()
        }))
    });
    FeatureStats {
        shape: first.shape.clone(),
        min: extreme(|p| &p.min, f64::min),
        max: extreme(|p| &p.max, f64::max),
        mean,
        std,
        count,
        quantiles,
    }
}

impl FeatureStats {
    /// (stat name, values) in lerobot's key order: min, max, mean, std, then the quantiles.
    fn vectors(&self) -> Vec<(&'static str, &Vec<f64>)> {
        let mut out = vec![("min", &self.min), ("max", &self.max), ("mean", &self.mean), ("std", &self.std)];
        if let Some(q) = &self.quantiles {
            out.extend(QUANTILE_KEYS.into_iter().zip(q.levels()));
        }
        out
    }

    /// JSON as lerobot writes it in stats.json / episodes_stats.jsonl: {"min": [...], "max": [...],
    /// "mean": [...], "std": [...], "count": [n], "q01": ...}; nested lists following `shape`
    /// (image [[[x]],[[y]],[[z]]]); quantile keys only when present. NaN and infinities, which JSON
    /// cannot hold, become null.
    pub fn to_json(&self) -> Value {
        let mut map = Map::new();
        for (name, values) in self.vectors() {
            map.insert(name.to_owned(), nest(values, &self.shape));
            if name == "std" {
                map.insert("count".to_owned(), Value::from(vec![self.count]));
            }
        }
        Value::Object(map)
    }

    /// Reads that JSON back (shape inferred from nesting); an error string for malformed input.
    /// A missing `count` (v2.0 `stats.json`) reads as 0.
    pub fn from_json(value: &Value) -> Result<FeatureStats, String> {
        let map = value.as_object().ok_or("stats: expected a JSON object")?;
        let read = |key: &str| -> Result<Option<Nested>, String> {
            map.get(key).map(|v| unnest(v, 0).map_err(|e| format!("stats `{key}`: {e}"))).transpose()
        };
        let (min, shape) = read("min")?.ok_or("stats: `min` is missing")?;
        let vector = |key: &str| -> Result<Vec<f64>, String> {
            let (values, s) = read(key)?.ok_or_else(|| format!("stats: `{key}` is missing"))?;
            if s != shape {
                return Err(format!("stats: `{key}` has shape {s:?}, `min` has {shape:?}"));
            }
            Ok(values)
        };
        let (max, mean, std) = (vector("max")?, vector("mean")?, vector("std")?);
        let present = QUANTILE_KEYS.iter().filter(|k| map.contains_key(**k)).count();
        let quantiles = match present {
            0 => None,
            5 => {
                let mut levels = Vec::with_capacity(5);
                for key in QUANTILE_KEYS {
                    levels.push(vector(key)?);
                }
                let levels: [Vec<f64>; 5] = levels.try_into().expect("five quantile levels");
                Some(Quantiles::from_levels(levels))
            }
            _ => return Err(format!("stats: {present} of the quantiles {QUANTILE_KEYS:?} present")),
        };
        let count = match map.get("count") {
            None => 0,
            Some(Value::Array(items)) if items.len() == 1 => count_of(&items[0])?,
            Some(v) => count_of(v)?,
        };
        Ok(FeatureStats { shape, min, max, mean, std, count, quantiles })
    }

    /// The flattened v3 episodes-parquet form, for a writer to turn into `stats/<feature>/<name>`
    /// columns: (stat name, flat values, shape) in lerobot's column order (min, max, mean, std,
    /// count, q01 … q99). lerobot's `count` column is int64 and so are min/max of integer features.
    pub fn columns(&self) -> Vec<(&'static str, Vec<f64>, Vec<usize>)> {
        let mut out: Vec<_> =
            self.vectors().into_iter().map(|(name, v)| (name, v.clone(), self.shape.clone())).collect();
        out.insert(4, ("count", vec![self.count as f64], vec![1]));
        out
    }
}

/// Flat values and their shape.
type Nested = (Vec<f64>, Vec<usize>);

fn nest(values: &[f64], shape: &[usize]) -> Value {
    match shape.split_first() {
        None => values.first().and_then(|&x| Number::from_f64(x)).map_or(Value::Null, Value::Number),
        Some((&n, inner)) => {
            let chunk: usize = inner.iter().product();
            // Too few values (hand-built stats) become nulls rather than a panic.
            let part = |i: usize| values.get(i * chunk..(i + 1) * chunk).unwrap_or(&[]);
            Value::Array((0..n).map(|i| nest(part(i), inner)).collect())
        }
    }
}

/// Flat values and shape of a nested list of numbers.
fn unnest(value: &Value, depth: usize) -> Result<Nested, String> {
    if depth > MAX_JSON_DEPTH {
        return Err("nested too deep".into());
    }
    match value {
        Value::Number(n) => Ok((vec![n.as_f64().ok_or("number out of range")?], vec![])),
        // lerobot writes the min / max of bool features as bools (`next.done`).
        Value::Bool(b) => Ok((vec![*b as u8 as f64], vec![])),
        Value::Array(items) => {
            let mut flat = Vec::new();
            let mut inner: Option<Vec<usize>> = None;
            for item in items {
                let (values, shape) = unnest(item, depth + 1)?;
                match &inner {
                    Some(s) if *s != shape => return Err(format!("ragged nesting ({s:?} next to {shape:?})")),
                    Some(_) => {}
                    None => inner = Some(shape),
                }
                flat.extend(values);
            }
            let mut shape = vec![items.len()];
            shape.extend(inner.unwrap_or_default());
            Ok((flat, shape))
        }
        Value::Null => Err("null where a number belongs".into()),
        _ => Err("expected numbers in nested lists".into()),
    }
}

fn count_of(value: &Value) -> Result<u64, String> {
    let bad = || format!("stats: `count` must be a non-negative integer, found {value}");
    match value {
        Value::Number(n) => n
            .as_u64()
            .or_else(|| n.as_f64().filter(|x| x.fract() == 0.0 && (0.0..1.8e19).contains(x)).map(|x| x as u64))
            .ok_or_else(bad),
        _ => Err(bad()),
    }
}

/// Stats of a numeric column as lerobot computes them: float32 columns are reduced in
/// float32 (its files show the rounding of that), others in f64.
pub(crate) fn column_stats(c: &NumericColumn) -> FeatureStats {
    let shape = lerobot_shape(&c.step_shape);
    if c.dtype == DType::F32 {
        let values: Vec<f32> = c.data.chunks_exact(4).map(|b| f32::from_le_bytes(b.try_into().unwrap())).collect();
        numeric_stats_f32(&values, &shape)
    } else {
        numeric_stats(&c.to_f64(), &shape)
    }
}

/// A LeRobot shape: a per-step scalar is `[1]`.
pub(crate) fn lerobot_shape(shape: &[usize]) -> Vec<usize> {
    if shape.is_empty() {
        vec![1]
    } else {
        shape.to_vec()
    }
}

#[cfg(test)]
mod tests {
    //! Expected values come from lerobot's own `compute_stats.py` (v0.4.4, and v0.6.1 where
    //! named) run with numpy 2.4 on the same inputs, and are compared bit for bit.
    use super::*;
    use serde_json::json;

    fn quantiles(s: &FeatureStats) -> [&Vec<f64>; 5] {
        s.quantiles.as_ref().expect("quantiles").levels()
    }

    fn assert_close(got: &[f64], want: &[f64], rel: f64) {
        assert_eq!(got.len(), want.len());
        for (g, w) in got.iter().zip(want) {
            assert!((g - w).abs() <= rel * w.abs().max(1e-300), "{got:?} vs {want:?}");
        }
    }

    /// Rows of three columns with a known answer, plain rationals so every language computes the
    /// same inputs.
    fn grid() -> Vec<f64> {
        (0..50).flat_map(|i| (0..3).map(move |j| ((i * 37 + j * 11) % 101) as f64 / 7.0 - 3.0 + j as f64)).collect()
    }

    #[test]
    fn numeric_small_array() {
        let s = numeric_stats(&[1.0, 2.0, 3.0, 5.0, 4.0, 0.0, 10.0, -1.5], &[2]);
        assert_eq!(s.shape, vec![2]);
        assert_eq!(s.count, 4);
        assert_eq!(s.min, vec![1.0, -1.5]);
        assert_eq!(s.max, vec![10.0, 5.0]);
        assert_eq!(s.mean, vec![4.5, 1.375]);
        assert_eq!(s.std, vec![3.3541019662496847, 2.433490291741473]);
        // q01 and q10 fall in the first bin, whose lower edge is min - 1e-10.
        let want: [&[f64]; 5] = [
            &[0.9999999999, -1.5000000001],
            &[0.9999999999, -1.5000000001],
            &[3.0015999999444802, 0.00019999994616015648],
            &[9.999280000099985, 4.999480000099984],
            &[9.999928000099999, 4.999948000099998],
        ];
        assert_eq!(quantiles(&s), want.map(|w| w.to_vec()).each_ref());
    }

    #[test]
    fn quantiles_are_lerobots_histogram_estimate() {
        let s = numeric_stats(&grid(), &[3]);
        assert_eq!(s.mean, vec![4.145714285714286, 4.985714285714286, 6.114285714285713]);
        assert_eq!(s.std, vec![4.231031137890138, 4.199343972088778, 4.167316956057567]);
        let want: [Vec<f64>; 5] = [
            vec![-3.0000000001, -2.0000000001, -0.8571428572428572],
            vec![-1.7114285715105313, -0.99760000008568, 0.14525714277146284],
            vec![4.002857142855183, 4.8571999999979605, 5.857257142853063],
            vec![9.857142857222858, 10.572000000079601, 11.714857142936744],
            vec![11.284285714385696, 11.99860000009998, 13.141457142957123],
        ];
        assert_eq!(quantiles(&s), want.each_ref());
        // Not np.quantile (linear), which gives -2.86 … 11.0757 for column 0.
        assert_ne!(s.quantiles.as_ref().unwrap().q50[0], 4.071428571428571);
    }

    #[test]
    fn single_column_is_summed_pairwise() {
        let x: Vec<f64> = (0..300).map(|i| (((i * 53) % 211) as f64 / 13.0).powi(2) / 10.0 - 5.0).collect();
        let s = numeric_stats(&x, &[1]);
        assert_eq!((s.shape.clone(), s.count), (vec![1], 300));
        assert_eq!((s.min[0], s.max[0]), (-5.0, 21.094674556213015));
        assert_eq!((s.mean[0], s.std[0]), (3.1556232741617354, 7.522267760709248));
        let want = [-5.0000000001, -4.8799644971405005, 1.4036331360437524, 14.174366863952281, 20.35880473382216];
        assert_eq!(quantiles(&s).map(|q| q[0]), want);
        assert_eq!(numeric_stats(&x, &[]), s);
    }

    #[test]
    fn float32_is_reduced_in_float32() {
        let g: Vec<f32> = grid().iter().map(|&x| x as f32).collect();
        let s = numeric_stats_f32(&g, &[3]);
        assert_eq!(s.min, vec![-3.0, -2.0, -0.8571428656578064]);
        assert_eq!(s.mean, vec![4.145714282989502, 4.985714435577393, 6.114285469055176]);
        assert_eq!(s.std, vec![4.23103141784668, 4.199344158172607, 4.167316436767578]);
        let want: [Vec<f64>; 5] = [
            vec![-3.0, -2.0, -0.8571428656578064],
            vec![-1.7114286422729492, -0.9976000785827637, 0.14525705575942993],
            vec![4.002857208251953, 4.857199668884277, 5.857256889343262],
            vec![9.859999656677246, 10.571999549865723, 11.71485710144043],
            vec![11.284285545349121, 11.998599529266357, 13.141457080841064],
        ];
        assert_eq!(quantiles(&s), want.each_ref());
    }

    #[test]
    fn one_step_and_multidim_follow_lerobot() {
        let s = numeric_stats(&[2.5, -1.0], &[2]);
        assert_eq!((s.count, s.std.clone(), s.mean.clone()), (1, vec![0.0, 0.0], vec![2.5, -1.0]));
        assert_eq!(quantiles(&s), [&s.mean; 5]);
        // Shape (2, 3) is reduced over steps and rows: stats of shape [3], count = steps.
        let x: Vec<f64> = (0..24).map(|i| (i as f64).powf(1.5)).collect();
        let s = numeric_stats(&x, &[2, 3]);
        assert_eq!((s.shape.clone(), s.count), (vec![3], 4));
        assert_eq!(s.mean, vec![39.894835302048726, 44.502928625444504, 49.41773748633045]);
        assert_eq!(s.std, vec![32.47155857396449, 34.21241505299783, 35.817415062119295]);
        assert_eq!(s.quantiles.as_ref().unwrap().q50, vec![27.003285540052907, 31.636306185451367, 36.48981571057383]);
        let empty = numeric_stats(&[], &[4]);
        assert_eq!((empty.count, empty.shape.clone(), empty.mean.len()), (0, vec![4], 4));
        assert!(empty.mean.iter().all(|x| x.is_nan()));
    }

    #[test]
    fn nan_spoils_only_its_element() {
        let s = numeric_stats(&[1.0, 2.0, f64::NAN, 3.0, 2.0, 5.0], &[2]);
        assert!([s.min[0], s.max[0], s.mean[0], s.std[0]].iter().all(|x| x.is_nan()));
        assert!(quantiles(&s).iter().all(|q| q[0].is_nan()));
        assert_eq!((s.min[1], s.max[1], s.mean[1]), (2.0, 5.0, 3.3333333333333335));
        assert_eq!(s.std[1], 1.2472191289246464);
        assert_eq!(s.quantiles.as_ref().unwrap().q50[1], 2.99989999996666);
    }

    #[test]
    fn sample_indices_match_lerobot() {
        assert_eq!(image_sample_indices(0), Vec::<usize>::new());
        assert_eq!(image_sample_indices(1), vec![0]);
        assert_eq!(image_sample_indices(10), (0..10).collect::<Vec<_>>());
        assert_eq!(image_sample_indices(100), (0..100).collect::<Vec<_>>());
        let want_393 = [
            0, 4, 8, 12, 16, 20, 24, 28, 32, 36, 40, 44, 48, 51, 55, 59, 63, 67, 71, 75, 79, 83, 87, 91, 95, 99, 103,
            107, 111, 115, 119, 123, 127, 131, 135, 139, 143, 147, 150, 154, 158, 162, 166, 170, 174, 178, 182, 186,
            190, 194, 198, 202, 206, 210, 214, 218, 222, 226, 230, 234, 238, 242, 245, 249, 253, 257, 261, 265, 269,
            273, 277, 281, 285, 289, 293, 297, 301, 305, 309, 313, 317, 321, 325, 329, 333, 337, 341, 344, 348, 352,
            356, 360, 364, 368, 372, 376, 380, 384, 388, 392,
        ];
        assert_eq!(image_sample_indices(393), want_393);
        let s = image_sample_indices(1000);
        assert_eq!((s.len(), s.iter().sum::<usize>(), s[88]), (177, 88412, 500));
        let s = image_sample_indices(20000);
        assert_eq!((s.len(), s.iter().sum::<usize>(), s[840]), (1681, 16809159, 10000));
        assert_eq!((&s[..5], &s[1676..]), (&[0, 12, 24, 36, 48][..], &[19951, 19963, 19975, 19987, 19999][..]));
    }

    #[test]
    fn aggregate_equals_stats_of_concatenation() {
        let g = grid();
        let (a, b) = g.split_at(20 * 3);
        let parts = [numeric_stats(a, &[3]), numeric_stats(b, &[3])];
        let agg = aggregate(&parts);
        let whole = numeric_stats(&g, &[3]);
        assert_eq!((agg.count, &agg.min, &agg.max, &agg.shape), (50, &whole.min, &whole.max, &whole.shape));
        assert_close(&agg.mean, &whole.mean, 1e-15);
        assert_close(&agg.std, &whole.std, 1e-15);
        // lerobot v0.4.4's aggregate_feature_stats on the same parts.
        assert_eq!(agg.mean, vec![4.145714285714286, 4.985714285714286, 6.114285714285713]);
        assert_eq!(agg.std, vec![4.231031137890138, 4.199343972088778, 4.167316956057566]);
        let q = agg.quantiles.as_ref().unwrap();
        assert_eq!(q.q01, vec![-2.8285714286714283, -1.7714285715285714, -0.6285714286714286]);
        assert_eq!(q.q50, vec![3.886137142853463, 4.77257714285275, 5.686611428563627]);
        // Quantiles survive only when every part has them; empty parts weigh nothing.
        let mut old = parts[0].clone();
        old.quantiles = None;
        assert!(aggregate(&[old, parts[1].clone()]).quantiles.is_none());
        assert_eq!(aggregate(&[parts[0].clone(), numeric_stats(&[], &[3]), parts[1].clone()]), agg);
    }

    /// Deterministic test frames, HWC.
    fn frames(n: usize, h: usize, w: usize, seed: usize) -> Vec<Vec<u8>> {
        (0..n)
            .map(|f| {
                let mut img = Vec::with_capacity(h * w * 3);
                for y in 0..h {
                    for x in 0..w {
                        for c in 0..3 {
                            img.push(((y * 3 + x * 5 + c * 70 + f * 11 + seed + (x * y) % 7) % 256) as u8);
                        }
                    }
                }
                img
            })
            .collect()
    }

    fn refs(frames: &[Vec<u8>]) -> Vec<&[u8]> {
        frames.iter().map(Vec::as_slice).collect()
    }

    #[test]
    fn image_stats_match_lerobot() {
        // 200x320 is strided by int(320 / 150) = 2, to 100x160.
        let f = frames(3, 200, 320, 0);
        let s = image_stats(&refs(&f), 200, 320, 3);
        assert_eq!((s.shape.clone(), s.count), (vec![3, 1, 1], 3));
        assert_eq!((s.min.clone(), s.max.clone()), (vec![0.0; 3], vec![1.0; 3]));
        assert_eq!(s.mean, vec![0.4988262951374054, 0.5002903938293457, 0.5008968710899353]);
        assert_eq!(s.std, vec![0.2894833981990814, 0.28923770785331726, 0.29032018780708313]);
        let q = s.quantiles.as_ref().unwrap();
        assert_eq!(q.q01, vec![0.007899999852273978, 0.007899999852273978, 0.007896116357200967]);
        assert_eq!(q.q50, vec![0.49806783120848963, 0.5018679528968938, 0.5018888785169016]);
        assert_eq!(q.q99, vec![0.992081338585156, 0.9920704350327001, 0.992075805729819]);
        // The true (numpy float64) std of those pixels, which v0.6 gets to float32 rounding.
        assert_close(&s.std, &[0.2894553567564713, 0.2892096315173885, 0.2902919231186659], 1e-4);

        let v04 = image_stats_v04(&refs(&f), 200, 320, 3);
        assert_eq!(v04.mean, vec![0.4988263071895425, 0.5002903594771242, 0.5008968954248366]);
        assert_eq!(v04.std, vec![0.0; 3]);
        let q = v04.quantiles.as_ref().unwrap();
        assert_eq!(q.q10, vec![0.09812727272695752, 0.09813882352909657, 0.09809122806986022]);
        assert_eq!(q.q90, vec![0.9018507772023876, 0.901845918367662, 0.9019089108914042]);

        // Below 300 pixels nothing is strided.
        let f = frames(2, 5, 4, 9);
        let s = image_stats(&refs(&f), 5, 4, 3);
        assert_eq!(s.min, vec![0.03529411926865578, 0.30980393290519714, 0.5843137502670288]);
        assert_eq!(s.mean, vec![0.11745098233222961, 0.3919607698917389, 0.6664705872535706]);
        assert_eq!(s.std, vec![0.03999181464314461, 0.03999193757772446, 0.03999193757772446]);
        assert_eq!(
            s.quantiles.as_ref().unwrap().q90,
            vec![0.16864471435546874, 0.4431545182770374, 0.7176642922794118]
        );

        // Taller than wide: the height sets the stride (310 / 150 = 2).
        let f = frames(2, 310, 100, 1);
        let v04 = image_stats_v04(&refs(&f), 310, 100, 3);
        assert_eq!(v04.mean, vec![0.5011051233396585, 0.49989272612270713, 0.5001700189753321]);
        assert_eq!(v04.quantiles.as_ref().unwrap().q50, vec![0.5018825396825412, 0.49819661016949, 0.4981929824561388]);
    }

    #[test]
    fn image_edge_cases_match_lerobot() {
        // Dark frames: v0.4 wraps 17² and 31² modulo 256, so one std is 0 and one is wrong.
        let mut dark = vec![vec![0u8; 4 * 6 * 3]; 2];
        for (f, value) in [(0, 3), (1, 17)] {
            dark[f].iter_mut().step_by(3).for_each(|p| *p = value);
        }
        dark[0][1] = 31;
        let v04 = image_stats_v04(&refs(&dark), 4, 6, 3);
        assert_eq!(v04.std, vec![0.0, 0.007444509717560594, 0.0]);
        assert_eq!(
            v04.quantiles.as_ref().unwrap().q99,
            vec![0.06666644705921568, 0.12155695686313717, 1.5529411764703618e-16]
        );
        let s = image_stats(&refs(&dark), 4, 6, 3);
        assert_eq!(s.std, vec![0.027450980618596077, 0.017363177612423897, 0.0]);
        assert_eq!(s.mean, vec![0.03921568766236305, 0.0025326795876026154, 0.0]);
        // float32 edges: 3 - 1e-10 rounds back to 3.
        assert_eq!(
            s.quantiles.as_ref().unwrap().q01,
            vec![0.011764705882352941, -3.921568679809537e-13, 1.5684621357694615e-18]
        );

        // One pixel: lerobot's basic path, quantiles = mean.
        let one = [7u8, 8, 9];
        let s = image_stats(&[&one[..]], 1, 1, 3);
        let want = vec![0.027450980392156862, 0.03137254901960784, 0.03529411764705882];
        assert_eq!((s.count, &s.min, &s.mean, &s.std), (1, &want, &want, &vec![0.0; 3]));
        assert_eq!(s, image_stats_v04(&[&one[..]], 1, 1, 3));

        // One channel is summed pairwise.
        let gray: Vec<Vec<u8>> = (0..3).map(|f| (0..12).map(|i| ((i * 23 + f) % 256) as u8).collect()).collect();
        let s = image_stats(&refs(&gray), 3, 4, 1);
        assert_eq!(
            (s.shape.clone(), s.mean.clone(), s.std.clone()),
            (vec![1, 1, 1], vec![0.5], vec![0.3113780915737152])
        );
        assert_eq!(
            quantiles(&s).map(|q| q[0]),
            [-3.921568744649079e-13, 0.09011999691233916, 0.4589999928193934, 0.9098799881280637, 0.9999279856962315]
        );

        assert_eq!(image_stats(&[], 10, 10, 3).count, 0);
    }

    #[test]
    fn json_round_trip() {
        let numeric = numeric_stats(&grid(), &[3]);
        let j = numeric.to_json();
        assert_eq!(j["count"], json!([50]));
        assert_eq!(j["q50"].as_array().unwrap().len(), 3);
        assert_eq!(FeatureStats::from_json(&j).unwrap(), numeric);
        let f = frames(2, 5, 4, 9);
        let image = image_stats(&refs(&f), 5, 4, 3);
        let j = image.to_json();
        assert_eq!(j["max"], json!([[[0.20392157137393951]], [[0.47843137383461]], [[0.7529411911964417]]]));
        assert_eq!(FeatureStats::from_json(&j).unwrap(), image);
        // Through text, serde_json's default float parser may land 1 ulp off (its `float_roundtrip`
        // feature makes it exact); the numbers it prints are exact.
        let text = serde_json::to_string(&j).unwrap();
        let back = FeatureStats::from_json(&serde_json::from_str(&text).unwrap()).unwrap();
        assert_eq!((&back.shape, back.count), (&image.shape, image.count));
        assert_close(&back.mean, &image.mean, 1e-15);
        assert_close(&back.quantiles.unwrap().q50, &image.quantiles.as_ref().unwrap().q50, 1e-15);
    }

    #[test]
    fn json_from_older_lerobot_and_malformed() {
        // v2.1 (episodes_stats.jsonl): integers, no quantiles.
        let v21 = json!({"min": [479], "max": [871], "mean": [675.0], "std": [113.44896062400336], "count": [393]});
        let s = FeatureStats::from_json(&v21).unwrap();
        assert_eq!((s.shape, s.min, s.count, s.quantiles), (vec![1], vec![479.0], 393, None));
        // v2.0 (stats.json): no count.
        let v20 = json!({"mean": [[[0.5]]], "std": [[[0.2]]], "max": [[[1.0]]], "min": [[[0.0]]]});
        let s = FeatureStats::from_json(&v20).unwrap();
        assert_eq!((s.shape, s.count), (vec![1, 1, 1], 0));
        // lerobot's bool features (`next.done`) keep min / max as bools.
        let flags = json!({"min": [false], "max": [true], "mean": [0.25], "std": [0.4], "count": [8]});
        let s = FeatureStats::from_json(&flags).unwrap();
        assert_eq!((s.min, s.max), (vec![0.0], vec![1.0]));

        let base = json!({"min": [0.0, 1.0], "max": [1.0, 2.0], "mean": [0.5, 1.5], "std": [0.1, 0.1], "count": [4]});
        let broken = |key: &str, value: Value| {
            let mut v = base.clone();
            v[key] = value;
            FeatureStats::from_json(&v)
        };
        assert!(FeatureStats::from_json(&json!([1, 2])).is_err());
        assert!(FeatureStats::from_json(&json!({"max": [1.0]})).is_err());
        assert!(broken("mean", json!([0.5])).is_err());
        assert!(broken("min", json!([[0.0], [1.0, 2.0]])).is_err());
        assert!(broken("std", json!(["a", "b"])).is_err());
        assert!(broken("std", json!([null, 0.1])).is_err());
        assert!(broken("count", json!([-1])).is_err());
        assert!(broken("count", json!([2.5])).is_err());
        assert!(broken("count", json!("4")).is_err());
        assert!(broken("q50", json!([0.5, 1.5])).is_err());
        assert_eq!(broken("count", json!(4)).unwrap().count, 4);
        let mut deep = json!(1.0);
        for _ in 0..100 {
            deep = json!([deep]);
        }
        assert!(broken("min", deep).is_err());
    }

    #[test]
    fn columns_in_lerobot_order() {
        let s = numeric_stats(&grid(), &[3]);
        let names: Vec<_> = s.columns().iter().map(|c| c.0).collect();
        assert_eq!(names, ["min", "max", "mean", "std", "count", "q01", "q10", "q50", "q90", "q99"]);
        let c = s.columns();
        assert_eq!((&c[4].1, &c[4].2), (&vec![50.0], &vec![1]));
        assert_eq!((&c[2].1, &c[2].2), (&s.mean, &vec![3]));
        let f = frames(1, 2, 2, 0);
        assert_eq!(image_stats(&refs(&f), 2, 2, 3).columns()[0].2, vec![3, 1, 1]);
    }

    /// /work/shared/fixtures/lerobot/v21_g1: episode 1 (393 frames) of a Unitree G1 dataset whose
    /// episodes_stats.jsonl an older lerobot (np.min/max/mean/std in float32) computed. Column 0 of
    /// `action` from its Parquet file.
    #[test]
    fn g1_fixture_episode_1() {
        let s = numeric_stats(&G1_EP1_ACTION0.map(f64::from), &[1]);
        assert_eq!((s.count, s.min[0], s.max[0]), (393, -0.5790455937385559, -0.5266774892807007));
        assert_close(&s.mean, &[-0.5450454950332642], 1e-6);
        assert_close(&s.std, &[0.011982524767518044], 1e-6);
        // What lerobot v0.4.4 writes for the same float32 column.
        let s = numeric_stats_f32(&G1_EP1_ACTION0, &[1]);
        assert_eq!((s.mean[0], s.std[0]), (-0.5450453758239746, 0.011981559917330742));
        let want =
            [-0.5788473081588745, -0.5622008562088012, -0.5416076183319092, -0.531425166130066, -0.5268128961324692];
        assert_eq!(quantiles(&s).map(|q| q[0]), want);

        // timestamp = frame_index / 30 in float64, index 479..=871: the fixture's values.
        let ts: Vec<f64> = (0..393).map(|i| i as f64 / 30.0).collect();
        let s = numeric_stats(&ts, &[1]);
        assert_eq!((s.min[0], s.max[0], s.mean[0]), (0.0, 13.066666666666666, 6.533333333333334));
        assert_close(&s.std, &[3.7816320208001124], 1e-15);
        let index: Vec<f64> = (479..=871).map(f64::from).collect();
        let s = numeric_stats(&index, &[]);
        assert_eq!((s.min[0], s.max[0], s.mean[0]), (479.0, 871.0, 675.0));
        assert_close(&s.std, &[113.44896062400336], 1e-15);
        // The sampled frame count of its camera stats.
        assert_eq!(image_sample_indices(393).len(), 100);
    }

    #[rustfmt::skip]
    const G1_EP1_ACTION0: [f32; 393] = [
        -0.5505399, -0.55155754, -0.55228, -0.55248076, -0.55261236, -0.55244154, -0.5524045, -0.5526929, -0.5528807, -0.5537776,
        -0.5543364, -0.553954, -0.5535376, -0.55297714, -0.55260867, -0.5518923, -0.55137575, -0.5498764, -0.5488499, -0.54857737,
        -0.5480608, -0.5470682, -0.5461754, -0.5460361, -0.5462491, -0.54668367, -0.54708374, -0.54756707, -0.5480484, -0.54839027,
        -0.54876685, -0.5497369, -0.55059046, -0.55226505, -0.55365884, -0.55512506, -0.5562372, -0.55760634, -0.55878246, -0.56022346,
        -0.5618039, -0.56328773, -0.56461364, -0.5660958, -0.5671124, -0.56827456, -0.5691301, -0.56963325, -0.569721, -0.5698993,
        -0.5699142, -0.56867254, -0.5676945, -0.5643888, -0.5613801, -0.55834967, -0.55572706, -0.553303, -0.5508525, -0.5495637,
        -0.54822487, -0.54782873, -0.54708, -0.5457745, -0.54433393, -0.54291946, -0.5414098, -0.5399091, -0.5384224, -0.53725773,
        -0.5359964, -0.53472465, -0.5334161, -0.5323012, -0.5312949, -0.5302984, -0.5293754, -0.52868104, -0.52789974, -0.5273537,
        -0.52670455, -0.5266775, -0.52670753, -0.5268117, -0.5270343, -0.5270006, -0.52713466, -0.5274063, -0.5275814, -0.5284609,
        -0.52917767, -0.5297527, -0.5303312, -0.5311333, -0.53174573, -0.53205633, -0.5323476, -0.5322808, -0.5322159, -0.532318,
        -0.53242177, -0.5327062, -0.53288585, -0.5332613, -0.5335226, -0.5335245, -0.5328526, -0.53213364, -0.5314792, -0.5312793,
        -0.5313167, -0.53137606, -0.53143036, -0.53175634, -0.5319993, -0.53199637, -0.53117096, -0.5304935, -0.530015, -0.52923745,
        -0.5288672, -0.52867675, -0.5290783, -0.5294966, -0.5296236, -0.52982503, -0.53001416, -0.5303423, -0.5305077, -0.5306613,
        -0.5309398, -0.5313488, -0.5317296, -0.5324891, -0.53309023, -0.5336169, -0.534024, -0.53443545, -0.5349123, -0.5352152,
        -0.53523433, -0.5351962, -0.5349191, -0.534787, -0.53509766, -0.5353625, -0.535872, -0.5361503, -0.5364011, -0.5367653,
        -0.5378124, -0.53859365, -0.53915817, -0.5394486, -0.5390541, -0.5387594, -0.53849447, -0.5382726, -0.5386174, -0.5388389,
        -0.53840774, -0.53788203, -0.5374429, -0.53658575, -0.53649443, -0.53628373, -0.5360023, -0.53585, -0.53545195, -0.53523004,
        -0.53485906, -0.53459436, -0.53496164, -0.53543115, -0.53599226, -0.5366541, -0.5372177, -0.53773886, -0.53780276, -0.5380759,
        -0.5385023, -0.5390134, -0.5394026, -0.5397826, -0.53934586, -0.53911895, -0.53923714, -0.53936803, -0.5397199, -0.5399374,
        -0.54016715, -0.5403467, -0.5400397, -0.53982264, -0.5396851, -0.53971803, -0.54020876, -0.5405643, -0.54082644, -0.54096526,
        -0.5410698, -0.54099923, -0.5402698, -0.5398754, -0.53961766, -0.5395026, -0.5395744, -0.53942907, -0.5393634, -0.5390821,
        -0.5391882, -0.5391531, -0.53853244, -0.5380373, -0.5375574, -0.5372409, -0.53733146, -0.5371714, -0.53735745, -0.53748864,
        -0.5374377, -0.537426, -0.53771675, -0.53798276, -0.53756166, -0.5372091, -0.5371281, -0.53717285, -0.5371267, -0.537124,
        -0.53755677, -0.53808653, -0.53854996, -0.5389118, -0.5389365, -0.5391591, -0.5392486, -0.5398813, -0.5403669, -0.540653,
        -0.5411413, -0.5415395, -0.54160845, -0.5417125, -0.5419877, -0.54219025, -0.54278535, -0.5431908, -0.54324377, -0.54328257,
        -0.5431084, -0.54302675, -0.5433366, -0.5434917, -0.54370934, -0.54386806, -0.5439673, -0.54343766, -0.54284036, -0.5424226,
        -0.54209524, -0.54185575, -0.5414604, -0.54097843, -0.5405622, -0.540152, -0.54035914, -0.5405622, -0.54111177, -0.54143816,
        -0.5414997, -0.54151416, -0.5414702, -0.5414631, -0.54141307, -0.5414702, -0.5409683, -0.5406667, -0.5404708, -0.5403672,
        -0.54037875, -0.5412367, -0.5422488, -0.54313624, -0.543512, -0.5437255, -0.54380435, -0.54414564, -0.5444803, -0.54470307,
        -0.54540837, -0.545964, -0.5464078, -0.54684097, -0.54707485, -0.5472512, -0.54733866, -0.547404, -0.54726565, -0.5469888,
        -0.5466541, -0.5464288, -0.5463517, -0.5461645, -0.54596174, -0.5457837, -0.54592925, -0.54611796, -0.54596245, -0.5459026,
        -0.54625946, -0.5466637, -0.54675, -0.5468157, -0.5469429, -0.5471547, -0.5477253, -0.5481704, -0.5487726, -0.54930633,
        -0.54944503, -0.5496761, -0.5493695, -0.5486759, -0.54819113, -0.5482104, -0.54838026, -0.54856783, -0.54917246, -0.5496007,
        -0.5499362, -0.55025935, -0.55015725, -0.5501071, -0.55088603, -0.5513766, -0.5517825, -0.5519938, -0.55231714, -0.5525798,
        -0.55312496, -0.5535116, -0.5539473, -0.55428696, -0.5544805, -0.55481887, -0.5547757, -0.5547962, -0.55492574, -0.55501187,
        -0.55563164, -0.5562356, -0.5569716, -0.55777794, -0.55841416, -0.55882597, -0.5592121, -0.5597904, -0.55990326, -0.55980194,
        -0.5598357, -0.5602999, -0.560892, -0.5614937, -0.5618727, -0.56207454, -0.5622019, -0.56229615, -0.5634242, -0.56428176,
        -0.56514, -0.5658648, -0.5662142, -0.5680984, -0.5697201, -0.571007, -0.5723617, -0.57321674, -0.5738281, -0.5744334,
        -0.5748868, -0.57546395, -0.57658505, -0.5774167, -0.57812554, -0.5786, -0.57867265, -0.5788014, -0.57879907, -0.5788531,
        -0.5789624, -0.5790456, -0.57901764,
    ];
}
