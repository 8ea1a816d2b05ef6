//! DINOv2's transformer blocks on the CPU over plain f32 buffers: the CPU path of
//! [`super::dinov2::Dinov2`].
//!
//! Why not candle's ops, as on CUDA: on the CPU about 40% of a candle forward pass went to
//! what is not a matrix product (a copy for every transpose and reshape of the heads, a
//! fresh allocation and page faults for every intermediate, scalar `erf`, a barrier per op),
//! which left us at 0.58-0.79x PyTorch's speed (docs/benchmarks.md). Here every product is
//! one call of the `gemm` crate (the kernels candle itself uses) on strided views, so the
//! heads are read in place from the fused query/key/value product; the layer scales and the
//! query's 1/sqrt(d) are folded into the weights at load; the residual adds accumulate in the
//! products themselves; and the buffers live across layers and batches.

use gemm::{gemm, Parallelism};
use rayon::prelude::*;

/// One block's weights, row-major [out, in] as Hugging Face stores them.
pub(super) struct CpuBlock {
    hidden: usize,
    inner: usize,
    heads: usize,
    eps: f32,
    norm1: (Vec<f32>, Vec<f32>),
    /// Query, key and value stacked: [3 * hidden, hidden]; the query rows carry 1/sqrt(d).
    qkv_weight: Vec<f32>,
    qkv_bias: Vec<f32>,
    /// The attention output projection with layer scale 1 folded in.
    out_weight: Vec<f32>,
    out_bias: Vec<f32>,
    norm2: (Vec<f32>, Vec<f32>),
    fc1_weight: Vec<f32>,
    fc1_bias: Vec<f32>,
    /// The MLP's second layer with layer scale 2 folded in.
    fc2_weight: Vec<f32>,
    fc2_bias: Vec<f32>,
}

/// The raw weights of one block as loaded, before folding.
pub(super) struct BlockWeights {
    pub norm1: (Vec<f32>, Vec<f32>),
    pub query: (Vec<f32>, Vec<f32>),
    pub key: (Vec<f32>, Vec<f32>),
    pub value: (Vec<f32>, Vec<f32>),
    pub output: (Vec<f32>, Vec<f32>),
    pub scale1: Vec<f32>,
    pub norm2: (Vec<f32>, Vec<f32>),
    pub fc1: (Vec<f32>, Vec<f32>),
    pub fc2: (Vec<f32>, Vec<f32>),
    pub scale2: Vec<f32>,
}

/// Buffers reused across blocks and batches (grown, never shrunk).
#[derive(Default)]
pub(super) struct Scratch {
    normed: Vec<f32>,
    qkv: Vec<f32>,
    attended: Vec<f32>,
    mlp: Vec<f32>,
}

fn grow(buffer: &mut Vec<f32>, len: usize) -> &mut [f32] {
    if buffer.len() < len {
        buffer.resize(len, 0.0);
    }
    &mut buffer[..len]
}

/// Rows scaled by `scale[row]`: diag(scale) * W.
fn scale_rows(weight: &[f32], columns: usize, scale: &[f32]) -> Vec<f32> {
    weight.chunks(columns).zip(scale).flat_map(|(row, s)| row.iter().map(move |w| w * s)).collect()
}

impl CpuBlock {
    pub(super) fn new(w: BlockWeights, hidden: usize, heads: usize, eps: f64) -> Self {
        let inner = w.fc1.1.len();
        let q_scale = vec![1.0 / ((hidden / heads) as f32).sqrt(); hidden];
        let mut qkv_weight = scale_rows(&w.query.0, hidden, &q_scale);
        qkv_weight.extend_from_slice(&w.key.0);
        qkv_weight.extend_from_slice(&w.value.0);
        let mut qkv_bias: Vec<f32> = w.query.1.iter().zip(&q_scale).map(|(b, s)| b * s).collect();
        qkv_bias.extend_from_slice(&w.key.1);
        qkv_bias.extend_from_slice(&w.value.1);
        Self {
            hidden,
            inner,
            heads,
            eps: eps as f32,
            norm1: w.norm1,
            qkv_weight,
            qkv_bias,
            out_weight: scale_rows(&w.output.0, hidden, &w.scale1),
            out_bias: w.output.1.iter().zip(&w.scale1).map(|(b, s)| b * s).collect(),
            norm2: w.norm2,
            fc1_weight: w.fc1.0,
            fc1_bias: w.fc1.1,
            fc2_weight: scale_rows(&w.fc2.0, inner, &w.scale2),
            fc2_bias: w.fc2.1.iter().zip(&w.scale2).map(|(b, s)| b * s).collect(),
        }
    }

    /// `x` is [batch * tokens, hidden], updated in place: x += attention(norm1(x)), then
    /// x += mlp(norm2(x)), as transformers' `Dinov2Layer`.
    pub(super) fn forward(&self, x: &mut [f32], batch: usize, tokens: usize, scratch: &mut Scratch) {
        let (h, rows) = (self.hidden, batch * tokens);
        debug_assert_eq!(x.len(), rows * h);
        let normed = grow(&mut scratch.normed, rows * h);
        layer_norm(x, normed, &self.norm1, h, self.eps);
        let qkv = grow(&mut scratch.qkv, rows * 3 * h);
        linear(normed, &self.qkv_weight, &self.qkv_bias, qkv, h, false);
        let attended = grow(&mut scratch.attended, rows * h);
        attention(qkv, attended, batch, tokens, h, self.heads);
        linear(attended, &self.out_weight, &self.out_bias, x, h, true);

        let normed = grow(&mut scratch.normed, rows * h);
        layer_norm(x, normed, &self.norm2, h, self.eps);
        let mlp = grow(&mut scratch.mlp, rows * self.inner);
        linear(normed, &self.fc1_weight, &self.fc1_bias, mlp, h, false);
        mlp.par_chunks_mut(self.inner * 16).for_each(|chunk| chunk.iter_mut().for_each(|v| *v = gelu(*v)));
        linear(mlp, &self.fc2_weight, &self.fc2_bias, x, self.inner, true);
    }
}

/// Row-wise layer norm of `x` [rows, h] into `out`, in f32 with the two-pass variance, as
/// torch's.
pub(super) fn layer_norm(x: &[f32], out: &mut [f32], (weight, bias): &(Vec<f32>, Vec<f32>), h: usize, eps: f32) {
    out.par_chunks_mut(h).zip(x.par_chunks(h)).for_each(|(o, row)| {
        let mean = row.iter().sum::<f32>() / h as f32;
        let var = row.iter().map(|v| (v - mean) * (v - mean)).sum::<f32>() / h as f32;
        let inv = 1.0 / (var + eps).sqrt();
        for (((o, v), w), b) in o.iter_mut().zip(row).zip(weight).zip(bias) {
            *o = (v - mean) * inv * w + b;
        }
    });
}

/// `out` [rows, out_dim] = x [rows, in_dim] W^T + bias, or `out` += that when `accumulate`
/// (the residual add). W is [out_dim, in_dim] row-major.
fn linear(x: &[f32], weight: &[f32], bias: &[f32], out: &mut [f32], in_dim: usize, accumulate: bool) {
    let out_dim = bias.len();
    let rows = x.len() / in_dim;
    debug_assert_eq!(out.len(), rows * out_dim);
    debug_assert_eq!(weight.len(), out_dim * in_dim);
    out.par_chunks_mut(out_dim * 16).for_each(|chunk| {
        for row in chunk.chunks_mut(out_dim) {
            if accumulate {
                row.iter_mut().zip(bias).for_each(|(o, b)| *o += b);
            } else {
                row.copy_from_slice(bias);
            }
        }
    });
    // SAFETY: the pointers cover rows x in_dim (x), out_dim x in_dim (weight) and rows x
    // out_dim (out) elements with the strides given, as the debug assertions check; `out`
    // is exclusively borrowed and does not alias the inputs.
    unsafe {
        product(
            (rows, out_dim, in_dim),
            out.as_mut_ptr(),
            out_dim,
            View { ptr: x.as_ptr(), row: in_dim, col: 1 },
            View { ptr: weight.as_ptr(), row: 1, col: in_dim },
            true,
            Parallelism::Rayon(rayon::current_num_threads()),
        )
    }
}

/// A strided f32 matrix: element (i, j) at `ptr + i * row + j * col`.
#[derive(Clone, Copy)]
struct View {
    ptr: *const f32,
    row: usize,
    col: usize,
}

/// dst (m x n, row stride `dst_row`, columns contiguous) = lhs (m x k) rhs (k x n), or dst +=
/// that when `accumulate`: the one place this module calls `gemm`.
///
/// # Safety
/// Each view and `dst` must cover its extent with the strides given; `dst` must not alias
/// `lhs` or `rhs`, and no other thread may touch that part of `dst` during the call.
unsafe fn product(
    (m, n, k): (usize, usize, usize),
    dst: *mut f32,
    dst_row: usize,
    lhs: View,
    rhs: View,
    accumulate: bool,
    parallelism: Parallelism,
) {
    let alpha = if accumulate { 1.0 } else { 0.0 };
    // SAFETY: the caller's contract is gemm's.
    unsafe {
        gemm(
            m,
            n,
            k,
            dst,
            1,
            dst_row as isize,
            accumulate,
            lhs.ptr,
            lhs.col as isize,
            lhs.row as isize,
            rhs.ptr,
            rhs.col as isize,
            rhs.row as isize,
            alpha,
            1.0,
            false,
            false,
            false,
            parallelism,
        )
    }
}

/// A raw pointer that may cross to rayon's threads; each task writes a disjoint block.
#[derive(Clone, Copy)]
struct SharedOut(*mut f32);
impl SharedOut {
    /// A method, so that closures capture the whole (Sync) wrapper, not its raw field.
    fn ptr(self) -> *mut f32 {
        self.0
    }
}
// SAFETY: used only by `attention`, whose tasks write disjoint (frame, head) column blocks.
unsafe impl Send for SharedOut {}
// SAFETY: as above.
unsafe impl Sync for SharedOut {}

/// Multi-head self-attention per frame: `qkv` [batch * tokens, 3h] (queries already scaled),
/// `out` [batch * tokens, h] with head j in columns j*d..(j+1)*d. One task per (frame, head),
/// each a single-threaded product on strided views of `qkv`.
fn attention(qkv: &[f32], out: &mut [f32], batch: usize, tokens: usize, h: usize, heads: usize) {
    let d = h / heads;
    let shared = SharedOut(out.as_mut_ptr());
    assert_eq!(out.len(), batch * tokens * h);
    assert_eq!(qkv.len(), batch * tokens * 3 * h);
    (0..batch * heads).into_par_iter().for_each_init(
        || vec![0f32; tokens * tokens],
        |scores, task| {
            let (frame, head) = (task / heads, task % heads);
            let base = frame * tokens * 3 * h + head * d;
            let (q, k, v) = (&qkv[base..], &qkv[base + h..], &qkv[base + 2 * h..]);
            let stride = 3 * h;
            // SAFETY: q and k are tokens x d views with row stride 3h inside `qkv` (the
            // asserts bound it); `scores` is a private tokens x tokens buffer.
            unsafe {
                product(
                    (tokens, tokens, d),
                    scores.as_mut_ptr(),
                    tokens,
                    View { ptr: q.as_ptr(), row: stride, col: 1 },
                    View { ptr: k.as_ptr(), row: 1, col: stride },
                    false,
                    Parallelism::None,
                )
            };
            for row in scores.chunks_mut(tokens) {
                softmax_in_place(row);
            }
            // SAFETY: this task alone writes the tokens x d block of frame `frame`, head `head`
            // (rows frame*tokens.., columns head*d..), inside `out` by the asserts; v is a
            // tokens x d view of `qkv` with row stride 3h.
            unsafe {
                product(
                    (tokens, d, tokens),
                    shared.ptr().add(frame * tokens * h + head * d),
                    h,
                    View { ptr: scores.as_ptr(), row: tokens, col: 1 },
                    View { ptr: v.as_ptr(), row: stride, col: 1 },
                    false,
                    Parallelism::None,
                )
            };
        },
    );
}

fn softmax_in_place(row: &mut [f32]) {
    let max = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    row.iter_mut().for_each(|v| *v = exp(*v - max));
    let sum: f32 = row.iter().sum();
    let inv = 1.0 / sum;
    row.iter_mut().for_each(|v| *v *= inv);
}

/// The exact GELU, x * (1 + erf(x / sqrt 2)) / 2, as torch's default.
fn gelu(x: f32) -> f32 {
    0.5 * x * (1.0 + erf(x * std::f32::consts::FRAC_1_SQRT_2))
}

/// erf to within 1.5e-7 (Abramowitz and Stegun 7.1.26), in a form the compiler vectorises
/// better than libm's branchy `erff`.
fn erf(x: f32) -> f32 {
    let a = x.abs();
    let t = 1.0 / (1.0 + 0.327_591_1 * a);
    let poly = t * (0.254_829_6 + t * (-0.284_496_7 + t * (1.421_413_8 + t * (-1.453_152_1 + t * 1.061_405_4))));
    let y = 1.0 - poly * exp(-a * a);
    y.copysign(x)
}

/// e^x to about 2e-7 relative for x <= 88 (0 below -87), branch-free so that loops over it
/// vectorise, where libm's `expf` is a call per element: x = n ln 2 + r with |r| <= ln 2 / 2,
/// e^r by its Taylor series to r^7 (remainder below 1.2e-8), times 2^n built in the exponent
/// bits.
#[inline(always)]
fn exp(x: f32) -> f32 {
    // Above 88 e^x overflows f32; below -87 it is under the smallest normal, taken as 0.
    let x = x.clamp(-87.0, 88.0);
    // Round to nearest by the 1.5 * 2^23 trick (SSE2 has no rounding instruction).
    const ROUND: f32 = 12_582_912.0;
    let n = (x * std::f32::consts::LOG2_E + ROUND) - ROUND;
    // ln 2 in two parts, so that n * ln 2 is exact enough for large n (Cody and Waite).
    let r = (x - n * 0.693_145_75) - n * 1.428_606_8e-6;
    let p = 1.0
        + r * (1.0
            + r * (0.5 + r * (1.0 / 6.0 + r * (1.0 / 24.0 + r * (1.0 / 120.0 + r * (1.0 / 720.0 + r / 5040.0))))));
    // n is an integer in [-126, 127] here, so 2^n is a normal float.
    p * f32::from_bits(((n as i32 + 127) as u32) << 23)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// erf by its Maclaurin series in f64 (exact to ~1e-12 for |x| <= 3).
    fn erf_series(x: f64) -> f64 {
        let (mut term, mut sum) = (x, x);
        for n in 1..200 {
            term *= -x * x / n as f64;
            sum += term / (2 * n + 1) as f64;
        }
        sum * 2.0 / std::f64::consts::PI.sqrt()
    }

    #[test]
    fn erf_is_within_its_bound() {
        let mut worst = 0f64;
        for i in -3000..=3000 {
            let x = i as f64 / 1000.0;
            worst = worst.max((erf(x as f32) as f64 - erf_series(x)).abs());
        }
        // The polynomial's 1.5e-7, plus f32 rounding of its terms.
        assert!(worst < 5e-7, "largest error {worst}");
        assert!((erf_series(1.0) - 0.842_700_792_949_715).abs() < 1e-12);
        assert_eq!(erf(0.0), 0.0);
        assert!(erf(4.0) > 0.999_999 && erf(-4.0) < -0.999_999);
    }

    #[test]
    fn exp_is_within_its_bound() {
        let mut worst = 0f64;
        for i in -87_000..=88_000 {
            let x = i as f32 / 1000.0;
            let want = (x as f64).exp();
            worst = worst.max(((exp(x) as f64 - want) / want).abs());
        }
        assert!(worst < 4e-7, "largest relative error {worst}");
        assert_eq!(exp(0.0), 1.0);
        assert!(exp(-1000.0) < 1e-37 && exp(f32::NEG_INFINITY) < 1e-37);
    }

    #[test]
    fn softmax_rows_sum_to_one_and_keep_order() {
        let mut row = vec![1.0, 3.0, 2.0, -50.0];
        softmax_in_place(&mut row);
        assert!((row.iter().sum::<f32>() - 1.0).abs() < 1e-6);
        assert!(row[1] > row[2] && row[2] > row[0] && row[3] < 1e-20);
    }

    #[test]
    fn linear_adds_bias_and_accumulates() {
        // x [2, 3], W [2, 3]
        let x = [1.0, 2.0, 3.0, -1.0, 0.0, 1.0];
        let w = [1.0, 0.0, 1.0, 0.5, 0.5, 0.5];
        let b = [10.0, 20.0];
        let mut out = vec![0.0; 4];
        linear(&x, &w, &b, &mut out, 3, false);
        assert_eq!(out, vec![14.0, 23.0, 10.0, 20.0]);
        linear(&x, &w, &b, &mut out, 3, true);
        assert_eq!(out, vec![28.0, 46.0, 20.0, 40.0]);
    }
}
