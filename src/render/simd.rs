//! AVX2 kernels of the birdview's hot loops, chosen at run time
//! ([`avx2`]): the static-layer resampling of eight pixels at once, the
//! convex fills of agent boxes and stop lines four pixels at once, and the
//! clearing of planes. Each computes exactly what its scalar twin computes
//! (the same float operations in the same order, no fused multiply-add), so
//! a birdview is bit for bit the same on every x86-64 machine; the tests
//! check that on random inputs. Other architectures use the scalar code.

#[cfg(target_arch = "x86_64")]
use std::arch::x86_64::*;

/// Whether the AVX2 kernels may run here (detected once, then a load), and
/// not switched off with `CITRA_NO_SIMD` (read once, for tests and
/// comparisons).
#[inline]
pub fn avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        use std::sync::atomic::{AtomicU8, Ordering};
        static STATE: AtomicU8 = AtomicU8::new(0); // 0 unknown, 1 no, 2 yes
        match STATE.load(Ordering::Relaxed) {
            2 => true,
            1 => false,
            _ => {
                let on = is_x86_feature_detected!("avx2") && std::env::var_os("CITRA_NO_SIMD").is_none();
                STATE.store(if on { 2 } else { 1 }, Ordering::Relaxed);
                on
            }
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Sets every value of `data` to 0.0.
#[inline]
pub fn clear(data: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    if avx2() {
        // SAFETY: avx2() said the CPU has AVX2.
        unsafe { clear_avx2(data) };
        return;
    }
    data.fill(0.0);
}

/// Plain vector stores: memset's `rep stosb` is no faster on planes of a
/// few KiB, and this keeps callgrind's count what the work is (it counts
/// `rep stosb` per byte).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn clear_avx2(data: &mut [f32]) {
    // black_box: a zero LLVM can see would turn the loop back into memset.
    let z = std::hint::black_box(_mm256_setzero_ps());
    let mut chunks = data.chunks_exact_mut(32);
    for c in &mut chunks {
        let p = c.as_mut_ptr();
        // SAFETY: the chunk holds 32 floats.
        unsafe {
            _mm256_storeu_ps(p, z);
            _mm256_storeu_ps(p.add(8), z);
            _mm256_storeu_ps(p.add(16), z);
            _mm256_storeu_ps(p.add(24), z);
        }
    }
    chunks.into_remainder().fill(0.0);
}

/// Eight pixels' footprints in one tile of `stride` x `stride` texels:
/// pixel j's texel coordinates within the tile are lane j of `lu`, `lv` in
/// 16.16 fixed point, each in [0, stride - 1) (the caller checks the view's
/// corners, so all pixels between are too). One 32-bit load per texel row
/// holds texel i (low half) and i + 1 (high half): `g0` the first row, `g1`
/// the second. `idx` is [`texel_index8`] of the coordinates.
///
/// # Safety
/// The CPU must have AVX2; `texels` must hold stride x stride texels; the
/// coordinates must be as said.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn footprint8(texels: &[u16], stride: __m256i, idx: __m256i) -> Footprint8 {
    let base = texels.as_ptr() as *const i32;
    // The last texel read, i + stride + 1, is within the tile.
    // SAFETY: every index is within the tile (the caller's promise).
    let (g0, g1) = unsafe { (_mm256_i32gather_epi32::<2>(base, idx), _mm256_i32gather_epi32::<2>(base, _mm256_add_epi32(idx, stride))) };
    // Uniform footprint: the four texels are equal (both rows, both halves).
    let uniform = _mm256_and_si256(_mm256_cmpeq_epi32(g0, g1), _mm256_cmpeq_epi32(_mm256_and_si256(g0, _mm256_set1_epi32(0xFFFF)), _mm256_srli_epi32::<16>(g0)));
    Footprint8 { g0, g1, uniform }
}

/// The four texels under each of eight pixels (see [`footprint8`]) and which
/// pixels' four are all equal (all ones in that lane).
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy)]
struct Footprint8 {
    g0: __m256i,
    g1: __m256i,
    uniform: __m256i,
}

/// The texel index (row v, column u) of eight pixels' first texel.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
pub(crate) fn texel_index8(stride: __m256i, lu: __m256i, lv: __m256i) -> __m256i {
    _mm256_add_epi32(_mm256_mullo_epi32(_mm256_srli_epi32::<16>(lv), stride), _mm256_srli_epi32::<16>(lu))
}

/// Both layers of each pixel's first texel, in [0, 1]: the value of a
/// uniform footprint.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
fn first_texel8(f: &Footprint8) -> (__m256, __m256) {
    let (ff, to_unit) = (_mm256_set1_epi32(0xFF), _mm256_set1_ps(1.0 / 255.0));
    let q0l = _mm256_and_si256(f.g0, ff);
    let q0h = _mm256_and_si256(_mm256_srli_epi32::<8>(f.g0), ff);
    (_mm256_mul_ps(_mm256_cvtepi32_ps(q0l), to_unit), _mm256_mul_ps(_mm256_cvtepi32_ps(q0h), to_unit))
}

/// Both layers of eight pixels blended bilinearly from their four texels,
/// except where the footprint is uniform: there the first texel's.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
fn blend8(f: &Footprint8, lu: __m256i, lv: __m256i) -> (__m256, __m256) {
    let (ff, to_unit, one) = (_mm256_set1_epi32(0xFF), _mm256_set1_ps(1.0 / 255.0), _mm256_set1_ps(1.0));
    let frac = _mm256_set1_epi32(0xFFFF);
    let inv = _mm256_set1_ps(1.0 / 65536.0);
    let ax = _mm256_mul_ps(_mm256_cvtepi32_ps(_mm256_and_si256(lu, frac)), inv);
    let ay = _mm256_mul_ps(_mm256_cvtepi32_ps(_mm256_and_si256(lv, frac)), inv);
    let (nx, ny) = (_mm256_sub_ps(one, ax), _mm256_sub_ps(one, ay));
    let w = [_mm256_mul_ps(nx, ny), _mm256_mul_ps(ax, ny), _mm256_mul_ps(nx, ay), _mm256_mul_ps(ax, ay)];
    let (g0, g1) = (f.g0, f.g1);
    let q0l = _mm256_and_si256(g0, ff);
    let q0h = _mm256_and_si256(_mm256_srli_epi32::<8>(g0), ff);
    let q1l = _mm256_and_si256(_mm256_srli_epi32::<16>(g0), ff);
    let q1h = _mm256_srli_epi32::<24>(g0);
    let q2l = _mm256_and_si256(g1, ff);
    let q2h = _mm256_and_si256(_mm256_srli_epi32::<8>(g1), ff);
    let q3l = _mm256_and_si256(_mm256_srli_epi32::<16>(g1), ff);
    let q3h = _mm256_srli_epi32::<24>(g1);
    // ((q0 w0 + q1 w1) + q2 w2) + q3 w3, as the scalar loop adds them.
    macro_rules! blend {
        ($a:expr, $b:expr, $c:expr, $d:expr) => {{
            let s = _mm256_mul_ps(_mm256_cvtepi32_ps($a), w[0]);
            let s = _mm256_add_ps(s, _mm256_mul_ps(_mm256_cvtepi32_ps($b), w[1]));
            let s = _mm256_add_ps(s, _mm256_mul_ps(_mm256_cvtepi32_ps($c), w[2]));
            let s = _mm256_add_ps(s, _mm256_mul_ps(_mm256_cvtepi32_ps($d), w[3]));
            _mm256_min_ps(_mm256_mul_ps(s, to_unit), one)
        }};
    }
    let (lo, hi) = (blend!(q0l, q1l, q2l, q3l), blend!(q0h, q1h, q2h, q3h));
    let first = first_texel8(f);
    let mask = _mm256_castsi256_ps(f.uniform);
    (_mm256_blendv_ps(lo, first.0, mask), _mm256_blendv_ps(hi, first.1, mask))
}

/// Eight pixels of both layers of one tile (coordinates as in
/// [`footprint8`], `idx` their [`texel_index8`]): the low layer (drivable
/// area, say) and the high layer (boundaries), exactly as
/// `tiles::texel_pair`'s scalar code computes them. Two tiles of one
/// raster (the map's and the lane directions') are read at the same
/// indices, worked out once.
///
/// # Safety
/// As [`footprint8`]'s.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
pub(crate) unsafe fn bilinear8(texels: &[u16], stride: __m256i, idx: __m256i, lu: __m256i, lv: __m256i) -> (__m256, __m256) {
    // SAFETY: the caller's.
    let f = unsafe { footprint8(texels, stride, idx) };
    if _mm256_movemask_epi8(f.uniform) == -1 {
        // Every pixel's footprint is uniform (most of a view): no blending.
        first_texel8(&f)
    } else {
        blend8(&f, lu, lv)
    }
}

/// [`crate::render::tiles::Against::apply`] on eight pixels' two layers:
/// the same float operations in the same order.
///
/// # Safety
/// The CPU must have AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
pub(crate) unsafe fn against8(lo: __m256, hi: __m256, fx: __m256, fy: __m256, offset: __m256) -> __m256 {
    let along = _mm256_sub_ps(_mm256_add_ps(_mm256_mul_ps(lo, fx), _mm256_mul_ps(hi, fy)), offset);
    let negated = _mm256_xor_ps(along, _mm256_set1_ps(-0.0));
    // f32::clamp(0, 1): `x < 0 -> 0` is max(0, x) with 0 first (so -0.0 and NaN
    // stay), `x > 1 -> 1` is min(1, x) with 1 first.
    _mm256_min_ps(_mm256_set1_ps(1.0), _mm256_max_ps(_mm256_setzero_ps(), negated))
}

/// The rows `r0..r1`, columns `c0..c1` of a convex fill into `data` (rows
/// of `w` floats): coverage clamp(0.5 - max_k (nx_k px + b_k), 0, 1) at each
/// pixel centre px, in f64, rounded to f32 and times `value`, kept where it
/// exceeds what is there; four columns at a time (the last group moved back
/// at the image's right edge; lanes outside `c0..c1` leave their pixels
/// alone). The same operations as
/// [`crate::render::coverage::edge_coverage`] (multiply, then add: no fused
/// multiply-add), so the results are equal.
///
/// # Safety
/// The CPU must have AVX2; `4 <= w`, `c1 <= w`, `r1 * w <= data.len()`
/// (asserted).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
pub(crate) unsafe fn edge_fill_rows(data: &mut [f32], w: usize, (c0, r0, c1, r1): (usize, usize, usize, usize), e: &crate::render::coverage::EdgeRows, value: f32) {
    use crate::render::coverage::MAX_EDGES;
    assert!(w >= 4 && c1 <= w && r1 * w <= data.len() && e.n <= MAX_EDGES);
    let n = e.n;
    let lanes = _mm_setr_epi32(0, 1, 2, 3);
    let (lo, hi) = (_mm_set1_epi32(c0 as i32), _mm_set1_epi32(c1 as i32));
    let (half, one, zero) = (_mm256_set1_pd(0.5), _mm256_set1_pd(1.0), _mm256_setzero_pd());
    let val = _mm_set1_ps(value);
    let mut nx = [zero; MAX_EDGES];
    for k in 0..n {
        nx[k] = _mm256_set1_pd(e.nx[k]);
    }
    for row in r0..r1 {
        let rb = e.row_offsets(row);
        let mut b = [zero; MAX_EDGES];
        for k in 0..n {
            b[k] = _mm256_set1_pd(rb[k]);
        }
        let mut c = c0;
        while c < c1 {
            let start = c.min(w - 4);
            let col = _mm_add_epi32(_mm_set1_epi32(start as i32), lanes);
            let px = _mm256_add_pd(_mm256_cvtepi32_pd(col), half);
            let mut worst = _mm256_set1_pd(f64::NEG_INFINITY);
            for k in 0..n {
                worst = _mm256_max_pd(worst, _mm256_add_pd(_mm256_mul_pd(nx[k], px), b[k]));
            }
            // clamp(0.5 - worst, 0, 1), then f64 -> f32 (round to nearest, as `as f32`).
            let cov = _mm256_cvtpd_ps(_mm256_min_pd(_mm256_max_pd(_mm256_sub_pd(half, worst), zero), one));
            let v = _mm_mul_ps(cov, val);
            // Lanes c0 <= col < c1 only.
            let inside = _mm_andnot_si128(_mm_cmpgt_epi32(lo, col), _mm_cmpgt_epi32(hi, col));
            // SAFETY: row < r1 and start + 4 <= w: within data (asserted above).
            unsafe {
                let p = data.as_mut_ptr().add(row * w + start);
                let old = _mm_loadu_ps(p);
                let take = _mm_and_ps(_mm_cmplt_ps(old, v), _mm_castsi128_ps(inside));
                _mm_storeu_ps(p, _mm_blendv_ps(old, v, take));
            }
            c = start + 4;
        }
    }
}

/// Lane offsets 0, d, 2d, ... 7d.
///
/// # Safety
/// The CPU must have AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
pub(crate) unsafe fn lanes(d: i32) -> __m256i {
    _mm256_mullo_epi32(_mm256_set1_epi32(d), _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clear_zeroes_every_length() {
        for n in [0usize, 1, 7, 31, 32, 33, 100, 4096] {
            let mut v = vec![0.7f32; n];
            clear(&mut v);
            assert!(v.iter().all(|x| *x == 0.0), "{n}");
        }
    }
}
