//! The vectorised inner products of the k-means++ screening pass: f32 rows against a centre,
//! and the quantised (i8) copy of the rows against it, each with an AVX2 path chosen at run
//! time and a portable sixteen-lane fallback the compiler vectorises.

/// f32 dot product with sixteen partial sums (vectorised), for the k-means++ screening pass.
#[inline(always)]
fn dot_f32_lanes(a: &[f32], b: &[f32]) -> f32 {
    const L: usize = 16;
    let len = a.len().min(b.len());
    let (a, b) = (&a[..len], &b[..len]);
    let mut acc = [0f32; L];
    let mut ca = a.chunks_exact(L);
    let mut cb = b.chunks_exact(L);
    for (x, y) in (&mut ca).zip(&mut cb) {
        for l in 0..L {
            acc[l] += x[l] * y[l];
        }
    }
    let tail: f32 = ca.remainder().iter().zip(cb.remainder()).map(|(x, y)| x * y).sum();
    acc.iter().sum::<f32>() + tail
}

/// # Safety
/// The CPU must support AVX2 (`fast_dot` checks before handing out its caller).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn dot_f32_avx2(a: &[f32], b: &[f32]) -> f32 {
    dot_f32_lanes(a, b)
}

fn dot_f32_avx2_safe(a: &[f32], b: &[f32]) -> f32 {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: only handed out by `fast_dot` after detecting AVX2.
    unsafe {
        dot_f32_avx2(a, b)
    }
    #[cfg(not(target_arch = "x86_64"))]
    dot_f32_lanes(a, b)
}

pub(super) fn fast_dot() -> fn(&[f32], &[f32]) -> f32 {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        return dot_f32_avx2_safe;
    }
    dot_f32_lanes
}

/// sum q_j c_j in f32 with sixteen partial sums (vectorised).
#[inline(always)]
fn dot_i8_lanes(q: &[i8], c: &[f32]) -> f32 {
    const L: usize = 16;
    let len = q.len().min(c.len());
    let (q, c) = (&q[..len], &c[..len]);
    let mut acc = [0f32; L];
    let mut cq = q.chunks_exact(L);
    let mut cc = c.chunks_exact(L);
    for (a, b) in (&mut cq).zip(&mut cc) {
        for l in 0..L {
            acc[l] += a[l] as f32 * b[l];
        }
    }
    let tail: f32 = cq.remainder().iter().zip(cc.remainder()).map(|(a, b)| *a as f32 * b).sum();
    acc.iter().sum::<f32>() + tail
}

/// # Safety
/// The CPU must support AVX2 and FMA (`fast_dot_i8` checks before handing out its caller).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn dot_i8_avx2(q: &[i8], c: &[f32]) -> f32 {
    use std::arch::x86_64::*;
    // SAFETY (the loads below): every pointer is offset by j + 8t + 8 <= j + 32 <= len, inside
    // both slices, and the unaligned load intrinsics have no alignment requirement.
    let len = q.len().min(c.len());
    let (qp, cp) = (q.as_ptr(), c.as_ptr());
    let mut acc = [_mm256_setzero_ps(); 4];
    let mut j = 0;
    while j + 32 <= len {
        for (t, a) in acc.iter_mut().enumerate() {
            let v = _mm256_cvtepi32_ps(_mm256_cvtepi8_epi32(_mm_loadl_epi64(qp.add(j + 8 * t) as *const __m128i)));
            *a = _mm256_fmadd_ps(v, _mm256_loadu_ps(cp.add(j + 8 * t)), *a);
        }
        j += 32;
    }
    let sum = _mm256_add_ps(_mm256_add_ps(acc[0], acc[1]), _mm256_add_ps(acc[2], acc[3]));
    let mut lanes = [0f32; 8];
    _mm256_storeu_ps(lanes.as_mut_ptr(), sum);
    lanes.iter().sum::<f32>() + dot_i8_lanes(&q[j..len], &c[j..len])
}

fn dot_i8_avx2_safe(q: &[i8], c: &[f32]) -> f32 {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: only handed out by `fast_dot_i8` after detecting AVX2 and FMA.
    unsafe {
        dot_i8_avx2(q, c)
    }
    #[cfg(not(target_arch = "x86_64"))]
    dot_i8_lanes(q, c)
}

pub(super) fn fast_dot_i8() -> fn(&[i8], &[f32]) -> f32 {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
        return dot_i8_avx2_safe;
    }
    dot_i8_lanes
}
