//! Sums of segment integrals along a pixel's spline in eight running sums, and the walk that
//! sums a pixel's segments from its knot levels and length codes on a level-pair table.
//!
//! The `r`-th segment pushed (from 0; segments passed over as clear are not pushed) goes into
//! sum `r mod 8`, and the eight are added pairwise at the end. The total is then the same
//! however the segments arrive, one by one on the knots or packed and summed eight at a time,
//! and a pixel's sum is not one chain of dependent additions per segment.

use super::levels::{length_of_code, pair, window16, ClearMask16, PAIRS};

/// Eight running sums of `C` channels and the number of segments pushed.
#[derive(Debug, Clone, Copy)]
pub struct PairSums<const C: usize> {
    s: [[f64; C]; 8],
    n: usize,
}

impl<const C: usize> Default for PairSums<C> {
    fn default() -> Self {
        PairSums { s: [[0.0; C]; 8], n: 0 }
    }
}

impl<const C: usize> PairSums<C> {
    /// The next segment's integral.
    #[inline(always)]
    pub fn push(&mut self, v: [f64; C]) {
        let s = &mut self.s[self.n & 7];
        for c in 0..C {
            s[c] += v[c];
        }
        self.n += 1;
    }
    /// The sum of every segment pushed.
    pub fn total(&self) -> [f64; C] {
        let s = &self.s;
        std::array::from_fn(|c| ((s[0][c] + s[1][c]) + (s[2][c] + s[3][c])) + ((s[4][c] + s[5][c]) + (s[6][c] + s[7][c])))
    }
}

impl PairSums<1> {
    /// The lengths of length codes `codes` ([`length_of_code`]), pushed in order.
    pub fn push_lengths(&mut self, codes: &[u16]) {
        if self.n != 0 {
            for &c in codes {
                self.push([length_of_code(c) as f64]);
            }
            return;
        }
        // Eight at a time, each into its sum (the same additions in the same order).
        let mut chunks = codes.chunks_exact(8);
        for c in &mut chunks {
            for (s, &c) in self.s.iter_mut().zip(c) {
                s[0] += length_of_code(c) as f64;
            }
        }
        self.n = codes.len() - chunks.remainder().len();
        for &c in chunks.remainder() {
            self.push([length_of_code(c) as f64]);
        }
    }
}

/// Pixels of at most this many knots take the scalar walk: on them, packing a window costs more
/// than its few segments (a 1024² float-simulation view of five knots a pixel: emission 17 →
/// 14 ms).
const SHORT: usize = 9;

/// Segments packed before they are summed, per batch.
const BATCH: usize = 256;

/// A thread's buffers for [`sum_codes`]: a batch of packed segments' pairs and lengths.
#[derive(Debug, Clone)]
pub struct SumScratch {
    idx: Box<[u32; BATCH + 16]>,
    len: Box<[f32; BATCH + 16]>,
}

impl Default for SumScratch {
    fn default() -> Self {
        SumScratch {
            idx: Box::new([0; BATCH + 16]),
            len: Box::new([0.0; BATCH + 16]),
        }
    }
}

/// A level-pair table: per level pair at [`pair`], `C` channels (one entry past the last
/// pair, zero, so that a vector load of an entry's channels may read a little past it).
pub(crate) fn pair_table<const C: usize>() -> Box<[[f32; C]]> {
    vec![[0.0f32; C]; PAIRS + 1].into_boxed_slice()
}

/// The integral over a segment between levels `i` and `j` of length `len` on a level-pair
/// table `g` ([`pair_table`]): the entry times the length, in `f32` (then added in `f64`).
#[inline(always)]
pub(crate) fn segment<const C: usize>(g: &[[f32; C]], i: u8, j: u8, len: f32) -> [f64; C] {
    g[pair(i, j)].map(|v| (v * len) as f64)
}

/// A pixel's segments on a level-pair table `g` ([`pair_table`]; the integral per unit
/// length, zero on a pair passed over) from its `n` knots' levels `lv` and its segments'
/// length codes (`codes[x]` the segment ending at knot `x`), those not clear pushed into
/// `sums` in order (none pushed yet); with `lens` (none pushed yet), every segment's length
/// pushed there too ([`PairSums::push_lengths`]). Both may go on past the pixel's knots (other
/// pixels': read for the windows' clear tests and masked off). With the clear ranges as
/// intervals (`iv`) 16 segments are tested at a time (with AVX2, on pixels of more than
/// [`SHORT`] knots, those not clear are packed, then summed without a branch); else `clear`
/// tests each segment.
#[allow(clippy::too_many_arguments)]
pub(crate) fn sum_codes<const C: usize>(
    g: &[[f32; C]],
    iv: Option<&ClearMask16>,
    clear: impl Fn(u8, u8) -> bool,
    lv: &[u8],
    codes: &[u16],
    n: usize,
    sums: &mut PairSums<C>,
    lens: Option<&mut PairSums<1>>,
    scratch: &mut SumScratch,
) {
    debug_assert_eq!(sums.n, 0, "a pixel's first segment");
    assert!(g.len() > PAIRS, "a level-pair table");
    let n = n.min(lv.len()).min(codes.len());
    if n < 2 {
        return;
    }
    let seg = |x: usize| segment(g, lv[x - 1], lv[x], length_of_code(codes[x]));
    let Some(iv) = iv else {
        for x in 1..n {
            if !clear(lv[x - 1], lv[x]) {
                sums.push(seg(x));
            }
        }
        if let Some(l) = lens {
            l.push_lengths(&codes[1..n]);
        }
        return;
    };
    #[cfg(target_arch = "x86_64")]
    if crate::lanes::avx2() && (C == 1 || C == 3) && n > SHORT {
        // SAFETY: the CPU has AVX2 (asked above); `g` has an entry past every pair.
        unsafe { avx2::sum_windows(g, iv, lv, codes, n, sums, lens, scratch) };
        return;
    }
    let _ = scratch;
    windows(g, iv, lv, codes, n, sums, lens);
}

/// [`sum_codes`] on clear intervals, window by window and segment by segment (the scalar
/// walk the AVX2 one equals bit for bit).
fn windows<const C: usize>(
    g: &[[f32; C]],
    iv: &ClearMask16,
    lv: &[u8],
    codes: &[u16],
    n: usize,
    sums: &mut PairSums<C>,
    lens: Option<&mut PairSums<1>>,
) {
    let mut i = 1;
    while i < n {
        let mut m = window16(iv, lv, i, n);
        while m != 0 {
            let x = i + m.trailing_zeros() as usize;
            sums.push(segment(g, lv[x - 1], lv[x], length_of_code(codes[x])));
            m &= m - 1;
        }
        i += 16;
    }
    if let Some(l) = lens {
        l.push_lengths(&codes[1..n]);
    }
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::*;
    use crate::tf::levels::LENGTH_CODE_SCALE;
    use std::arch::x86_64::*;

    /// The lengths of the eight length codes at `c` ([`length_of_code`]: the code's bits
    /// shifted into a float, times a power of two).
    #[inline(always)]
    unsafe fn lengths8(c: *const u16) -> __m256 {
        let code = _mm256_cvtepu16_epi32(_mm_loadu_si128(c as *const __m128i));
        _mm256_mul_ps(
            _mm256_castsi256_ps(_mm256_slli_epi32::<13>(code)),
            _mm256_set1_ps(LENGTH_CODE_SCALE),
        )
    }

    /// The lanes of the low eight bits of `m`.
    #[inline(always)]
    unsafe fn lanes8(m: u32) -> __m256i {
        let bits = _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128);
        _mm256_cmpeq_epi32(_mm256_and_si256(_mm256_set1_epi32(m as i32), bits), bits)
    }

    /// The segments ending at knots `1 .. 17` of `l` (levels `l[0 ..= 16]`, length codes
    /// `c[0 .. 16]` for knots `1 ..= 16`) whose bits are set in `m`, packed at `q ..` of
    /// `idx` (their pairs) and `len` (their lengths); the new count.
    #[inline(always)]
    unsafe fn pack16(l: *const u8, c: *const u16, m: u32, mut q: usize, idx: &mut [u32; BATCH + 16], len: &mut [f32; BATCH + 16]) -> usize {
        debug_assert!(q + 16 <= BATCH + 16);
        for h in 0..2 {
            let keep = (m >> (8 * h)) & 0xff;
            let a = _mm256_cvtepu8_epi32(_mm_loadl_epi64(l.add(8 * h) as *const __m128i));
            let b = _mm256_cvtepu8_epi32(_mm_loadl_epi64(l.add(8 * h + 1) as *const __m128i));
            // `pair(a, b)`: `((b − a) mod 256) · 256 + a`.
            let p = _mm256_or_si256(
                _mm256_slli_epi32::<8>(_mm256_and_si256(_mm256_sub_epi32(b, a), _mm256_set1_epi32(0xff))),
                a,
            );
            let lens = lengths8(c.add(8 * h));
            let sel = _mm256_cvtepu8_epi32(_mm_loadl_epi64(crate::lanes::PACK[keep as usize].as_ptr() as *const __m128i));
            _mm256_storeu_si256(idx.as_mut_ptr().add(q) as *mut __m256i, _mm256_permutevar8x32_epi32(p, sel));
            _mm256_storeu_ps(len.as_mut_ptr().add(q), _mm256_permutevar8x32_ps(lens, sel));
            q += keep.count_ones() as usize;
        }
        q
    }

    /// Packed segments `idx[..q]`, `len[..q]`, the `r`-th into sum `r mod 8` (`q` a multiple
    /// of eight, or the pixel's last): eight at a time, each into its own sum (registers, no
    /// chain through memory).
    #[inline(always)]
    unsafe fn add<const C: usize>(g: &[[f32; C]], idx: &[u32], len: &[f32], acc1: &mut [f64; 8], acc3: &mut [__m256d; 8]) {
        let table = g.as_ptr() as *const f32;
        let one = |k: usize, p: u32, l: f32, acc1: &mut [f64; 8], acc3: &mut [__m256d; 8]| {
            if C == 1 {
                acc1[k] += (*table.add(p as usize) * l) as f64;
            } else {
                // The entry's three channels and the next entry's first (multiplied into a
                // lane that is not read).
                let e = _mm_mul_ps(_mm_loadu_ps(table.add(3 * p as usize)), _mm_set1_ps(l));
                acc3[k] = _mm256_add_pd(acc3[k], _mm256_cvtps_pd(e));
            }
        };
        let (mut a1, mut a3) = (*acc1, *acc3);
        let (ic, lc) = (idx.chunks_exact(8), len.chunks_exact(8));
        let (ir, lr) = (ic.remainder(), lc.remainder());
        for (i8, l8) in ic.zip(lc) {
            for k in 0..8 {
                one(k, i8[k], l8[k], &mut a1, &mut a3);
            }
        }
        for (k, (&p, &l)) in ir.iter().zip(lr).enumerate() {
            one(k, p, l, &mut a1, &mut a3);
        }
        (*acc1, *acc3) = (a1, a3);
    }

    /// [`sum_codes`] on clear intervals for one or three channels: each window's segments
    /// not clear packed (whether or not there are any: no branch), then summed in batches;
    /// with `lens`, each window's sixteen lengths added too (those past the pixel's knots as
    /// zero), the length of segment `x` (the pixel's `x − 1`) into sum `(x − 1) mod 8`.
    #[allow(clippy::too_many_arguments)]
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn sum_windows<const C: usize>(
        g: &[[f32; C]],
        iv: &ClearMask16,
        lv: &[u8],
        codes: &[u16],
        n: usize,
        sums: &mut PairSums<C>,
        lens: Option<&mut PairSums<1>>,
        scratch: &mut SumScratch,
    ) {
        let (idx, len) = (&mut *scratch.idx, &mut *scratch.len);
        let mut acc_len = [_mm256_setzero_pd(); 2];
        let (mut acc1, mut acc3) = ([0.0f64; 8], [_mm256_setzero_pd(); 8]);
        let (mut q, mut done) = (0, 0);
        let (mut wb, mut cb): ([u8; 17], [u16; 16]);
        let mut i = 1;
        while i < n {
            let m = window16(iv, lv, i, n);
            let (l, c) = if i + 16 <= lv.len() && i + 16 <= codes.len() {
                (lv.as_ptr().add(i - 1), codes.as_ptr().add(i))
            } else {
                // At the end of the knots, from copies padded past the pixel's last knot
                // (their bits are off).
                let r = n - i;
                wb = [lv[n - 1]; 17];
                wb[..=r].copy_from_slice(&lv[i - 1..n]);
                cb = [0; 16];
                cb[..r].copy_from_slice(&codes[i..n]);
                (wb.as_ptr(), cb.as_ptr())
            };
            q = pack16(l, c, m, q, idx, len);
            if lens.is_some() {
                // The lengths of the window's segments in the pixel (past its last knot, zero).
                let inside = if n - i >= 16 { 0xffff } else { (1u32 << (n - i)) - 1 };
                for h in 0..2 {
                    let l = _mm256_and_ps(lengths8(c.add(8 * h)), _mm256_castsi256_ps(lanes8(inside >> (8 * h))));
                    acc_len[0] = _mm256_add_pd(acc_len[0], _mm256_cvtps_pd(_mm256_castps256_ps128(l)));
                    acc_len[1] = _mm256_add_pd(acc_len[1], _mm256_cvtps_pd(_mm256_extractf128_ps::<1>(l)));
                }
            }
            i += 16;
            if q >= BATCH {
                // Whole eights, so that the next batch's first goes into sum 0 again.
                let whole = q & !7;
                add(g, &idx[..whole], &len[..whole], &mut acc1, &mut acc3);
                idx.copy_within(whole..q, 0);
                len.copy_within(whole..q, 0);
                done += whole;
                q -= whole;
            }
        }
        add(g, &idx[..q], &len[..q], &mut acc1, &mut acc3);
        for (k, s) in sums.s.iter_mut().enumerate() {
            if C == 1 {
                s[0] += acc1[k];
            } else {
                let mut v = [0.0f64; 4];
                _mm256_storeu_pd(v.as_mut_ptr(), acc3[k]);
                for c in 0..C {
                    s[c] += v[c];
                }
            }
        }
        sums.n = done + q;
        if let Some(lens) = lens {
            let mut v = [0.0f64; 8];
            _mm256_storeu_pd(v.as_mut_ptr(), acc_len[0]);
            _mm256_storeu_pd(v.as_mut_ptr().add(4), acc_len[1]);
            for (s, v) in lens.s.iter_mut().zip(v) {
                s[0] += v;
            }
            lens.n = n - 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spline::testing::Rng;
    use crate::tf::levels::{ClearRanges, MAX_LEVELS};
    use crate::tf::{RangeMaxTable, TableKind, TfPoint, TieRule, TransferFunction};

    /// A TF clear below `cut` and on one stretch above it, as a range-max table.
    fn clear_below(cut: f32, rng: &mut Rng) -> RangeMaxTable {
        let pt = |s: f32, a: f32| TfPoint {
            s,
            rgba: [0.5, 0.5, 0.5, a],
        };
        let hole = cut + (1.0 - cut) * rng.unit() as f32 * 0.8;
        let pts = vec![
            pt(0.0, 0.0),
            pt(cut, 0.0),
            pt(hole, 0.6),
            pt(hole + 0.01, 0.0),
            pt(hole + 0.05, 0.0),
            pt(1.0, 1.0),
        ];
        let tf = TransferFunction::new(pts, 1.0).unwrap();
        RangeMaxTable::new(tf.table(256).unwrap(), TieRule::Smaller, TableKind::Sparse).unwrap()
    }

    /// A pixel's levels: a random walk that stays a while in the clear and in the rest.
    fn walk(rng: &mut Rng, n: usize) -> (Vec<u8>, Vec<u16>) {
        let mut l = (rng.next_u64() % 256) as i32;
        let lv = (0..n)
            .map(|_| {
                l = (l + (rng.next_u64() % 21) as i32 - 10).clamp(0, 255);
                l as u8
            })
            .collect();
        // Some zero-length segments (code 0) among lengths across many octaves.
        let codes = (0..n)
            .map(|_| {
                if rng.next_u64().is_multiple_of(17) {
                    0
                } else {
                    crate::tf::levels::length_code((2.0f32).powf(rng.unit() as f32 * 12.0 - 8.0))
                }
            })
            .collect();
        (lv, codes)
    }

    #[test]
    fn the_vector_walk_sums_as_the_segment_walk_bit_for_bit() {
        let mut rng = Rng(0x5a_b5);
        let mut scratch = SumScratch::default();
        let (mut long, mut cases) = (0, 0);
        for case in 0..300 {
            let rm = clear_below(0.2 + 0.6 * rng.unit() as f32, &mut rng);
            let cr = ClearRanges::new(&rm, MAX_LEVELS);
            let Some(iv) = cr.intervals() else { continue };
            let iv = iv.mask16();
            // A table of one and of three channels: each pair's entry, zero where clear.
            let mut g1 = pair_table::<1>();
            let mut g3 = pair_table::<3>();
            for i in 0..=255u8 {
                for j in 0..=255u8 {
                    if !cr.clear(i as usize, j as usize) {
                        let v = rng.unit() as f32;
                        g1[pair(i, j)] = [v];
                        g3[pair(i, j)] = [v, 0.5 * v, (rng.unit() as f32) * 3.0];
                    }
                }
            }
            // Pixels of every size, up to more segments not clear than one batch holds;
            // the knots go on with another pixel's (read, masked off), or end the array.
            let n = [2, 3, 16, 17, 18, 33, 100, 700, 2000][case % 9];
            let extra = if case % 2 == 0 { 17 } else { 0 };
            let (lv, codes) = walk(&mut rng, n + extra);
            let one = |sums: &mut PairSums<1>, lens: Option<&mut PairSums<1>>| windows(&g1, &iv, &lv, &codes, n, sums, lens);
            let (mut want1, mut want_len) = (PairSums::default(), PairSums::default());
            one(&mut want1, Some(&mut want_len));
            let mut want3 = PairSums::default();
            windows(&g3, &iv, &lv, &codes, n, &mut want3, None);
            // The segment walk itself against the sum it stands for.
            let (mut plain, mut plain_len) = (0.0f64, 0.0f64);
            for x in 1..n {
                plain_len += length_of_code(codes[x]) as f64;
                if !cr.clear(lv[x - 1] as usize, lv[x] as usize) {
                    plain += (g1[pair(lv[x - 1], lv[x])][0] * length_of_code(codes[x])) as f64;
                }
            }
            assert!((want1.total()[0] - plain).abs() <= 1e-12 * (1.0 + plain), "case {case}");
            assert!((want_len.total()[0] - plain_len).abs() <= 1e-12 * (1.0 + plain_len), "case {case}");
            long += (want1.n > BATCH) as usize;
            cases += 1;
            #[cfg(target_arch = "x86_64")]
            if crate::lanes::avx2() {
                let (mut got1, mut got_len, mut got3) = (PairSums::default(), PairSums::default(), PairSums::default());
                // SAFETY: the CPU has AVX2; the tables have an entry past every pair.
                unsafe {
                    avx2::sum_windows(&g1, &iv, &lv, &codes, n, &mut got1, Some(&mut got_len), &mut scratch);
                    avx2::sum_windows(&g3, &iv, &lv, &codes, n, &mut got3, None, &mut scratch);
                }
                let bits = |s: &[[f64; 3]]| s.iter().map(|v| v.map(f64::to_bits)).collect::<Vec<_>>();
                assert_eq!(got1.n, want1.n, "case {case}");
                assert_eq!(
                    got1.s.map(|v| v[0].to_bits()),
                    want1.s.map(|v| v[0].to_bits()),
                    "case {case}: one channel"
                );
                assert_eq!(
                    got_len.s.map(|v| v[0].to_bits()),
                    want_len.s.map(|v| v[0].to_bits()),
                    "case {case}: lengths"
                );
                assert_eq!(bits(&got3.s), bits(&want3.s), "case {case}: three channels");
            }
        }
        assert!(cases > 200 && long > 5, "{cases} cases, {long} over a batch");
    }
}
