//! The lanes' walk of [`super::Pre`] on the level-pair table, written once for every vector
//! width: [`Lanes`] is what a width supplies (a handful of operations on `W` floats, masks
//! and the loads that suit its registers: `avx2.rs` for eight lanes, `avx512.rs` for
//! sixteen), and [`render`] the walk itself, expanded into each width's entry point compiled
//! for its instructions. Each lane does, for its pixel, the operations of the scalar
//! reference ([`super::composite_step`] and [`crate::tf::levels::exp_neg`]) in the same
//! order, so every width gives the pixel alone's result bit for bit (tested against it).

use super::{
    emit, levels_of, opaque_lanes, piece_level, pieces, LaneScratch, LevelEntries, LevelPixel, EVENTS, IDLE, LANE, OPAQUE_T, ROUND, SPLIT_X,
};
use crate::render::Rgba;
use crate::tf::levels::window16;
use crate::tf::levels::{pair, ClearMask16};
use std::arch::x86_64::{__m128, _mm_loadu_ps, _mm_setzero_ps};

/// `W` lanes of one vector width. Every method is a few intrinsics, inlined into the width's
/// entry point (`#[target_feature]`), which is what makes calling them sound.
pub(super) trait Lanes<const W: usize> {
    /// `W` floats.
    type F: Copy;
    /// `W` 32-bit integers.
    type I: Copy;
    /// A mask of `W` lanes.
    type M: Copy;
    unsafe fn splat(v: f32) -> Self::F;
    unsafe fn add(a: Self::F, b: Self::F) -> Self::F;
    unsafe fn sub(a: Self::F, b: Self::F) -> Self::F;
    unsafe fn mul(a: Self::F, b: Self::F) -> Self::F;
    unsafe fn min(a: Self::F, b: Self::F) -> Self::F;
    unsafe fn max(a: Self::F, b: Self::F) -> Self::F;
    /// `−a` (the sign bit flipped).
    unsafe fn neg(a: Self::F) -> Self::F;
    unsafe fn floor(a: Self::F) -> Self::F;
    /// `2ⁿ` for whole `n` in [−126, 127], from the exponent bits.
    unsafe fn pow2(n: Self::F) -> Self::F;
    unsafe fn load(p: *const f32) -> Self::F;
    unsafe fn store(v: Self::F, out: &mut [f32; W]);
    /// The `W × W` floats `r` (row j: lane j's values) by column: vector `i` holds element
    /// `i` of every row.
    unsafe fn transpose(r: [Self::F; W]) -> [Self::F; W];
    unsafe fn load_counts(c: &[i32; W]) -> Self::I;
    /// The lanes whose count is above `s`.
    unsafe fn above(c: Self::I, s: i32) -> Self::M;
    /// The lanes of `m` where `a ≥ b` (ordered: not where either is NaN).
    unsafe fn and_at_least(m: Self::M, a: Self::F, b: Self::F) -> Self::M;
    /// The lanes of the bits of `m`.
    unsafe fn bits(m: u32) -> Self::M;
    /// `a` in the lanes of `m`, `b` in the others.
    unsafe fn select(m: Self::M, a: Self::F, b: Self::F) -> Self::F;
    /// `a · b` in the lanes of `m`, 0 in the others.
    unsafe fn mul_where(m: Self::M, a: Self::F, b: Self::F) -> Self::F;
    /// `W` level-pair entries (premultiplied colour and optical depth; lane `j`'s at `e[j]`)
    /// as four vectors of one channel each: red, green, blue, optical depth.
    unsafe fn channels(e: [__m128; W]) -> [Self::F; 4];
    /// Store the segments ending at knots `i .. i + 16` (levels `lv`, length codes `len`)
    /// whose bits are set in `m` and whose length code is not zero at `q ..` of `out`,
    /// packed to the front; the new count.
    #[allow(clippy::too_many_arguments)]
    unsafe fn pack16(lv: &[u8], len: &[u16], i: usize, m: u32, q: usize, out: &mut Batch<'_>, k: f32) -> usize;
}

/// One lane's part of a batch: its segments' entries (byte offsets in the level-pair table)
/// and lengths (over the table's reference length, `depth_of`: code bits times `k`).
pub(super) struct Batch<'a> {
    pub(super) entry: &'a mut [u32; LANE],
    pub(super) len: &'a mut [f32; LANE],
}

/// A width's [`Lanes::splat`], [`Lanes::add`], [`Lanes::sub`], [`Lanes::mul`],
/// [`Lanes::min`], [`Lanes::max`] and [`Lanes::load`]: the intrinsics of its float vector `$v`, one each.
macro_rules! arithmetic {
    ($v:ty, $splat:ident, $add:ident, $sub:ident, $mul:ident, $min:ident, $max:ident, $load:ident) => {
        #[inline(always)]
        unsafe fn splat(v: f32) -> $v {
            $splat(v)
        }
        #[inline(always)]
        unsafe fn add(a: $v, b: $v) -> $v {
            $add(a, b)
        }
        #[inline(always)]
        unsafe fn sub(a: $v, b: $v) -> $v {
            $sub(a, b)
        }
        #[inline(always)]
        unsafe fn mul(a: $v, b: $v) -> $v {
            $mul(a, b)
        }
        #[inline(always)]
        unsafe fn min(a: $v, b: $v) -> $v {
            $min(a, b)
        }
        #[inline(always)]
        unsafe fn max(a: $v, b: $v) -> $v {
            $max(a, b)
        }
        #[inline(always)]
        unsafe fn load(p: *const f32) -> $v {
            $load(p)
        }
    };
}
pub(super) use arithmetic;

/// The segments of one pixel of `n` knots (the first of `lv`, their levels, and of `len`, the
/// length codes of the segments ending at them; both may go on with other pixels': read and
/// masked off) that are not clear and not of length code zero, from the segment ending at
/// knot `*i`, into `out` (in order) from `q0` on, until at least [`ROUND`] are there or the knots end; `*i`
/// moves past them. The new count.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
unsafe fn gather<const W: usize, L: Lanes<W>>(
    t: &LevelEntries,
    iv: Option<&ClearMask16>,
    lv: &[u8],
    len: &[u16],
    n: usize,
    i: &mut usize,
    q0: usize,
    out: &mut Batch<'_>,
    k: f32,
) -> usize {
    let mut q = q0;
    // Length codes above this may be of a segment over SPLIT_X reference lengths (no code at
    // or below it is): only windows with such a segment are looked at by `split_long`.
    let long = ((SPLIT_X / k).to_bits() >> 13) as u16;
    match iv {
        None => {
            // Clear ranges that are not a few intervals: segment by segment.
            while q < ROUND && *i < n {
                let (a, b, code) = (lv[*i - 1], lv[*i], len[*i]);
                if !t.clear(a, b) && code != 0 {
                    out.entry[q] = (pair(a, b) as u32) << 4;
                    out.len[q] = crate::tf::levels::length_bits(code) * k;
                    q = if code > long { split_long(t, out, q, q + 1) } else { q + 1 };
                }
                *i += 1;
            }
        }
        Some(iv) => {
            while q < ROUND && *i < n {
                // Packed whether or not any is set (no branch to mispredict).
                let m = window16(iv, lv, *i, n);
                let q0 = q;
                let lm;
                if *i + 16 <= lv.len() {
                    q = L::pack16(lv, len, *i, m, q, out, k);
                    lm = long16(len, *i, long);
                } else {
                    // At the end of the knots, from copies padded past the pixel's last knot
                    // (their bits are off).
                    let r = n - *i;
                    let (mut wb, mut lb) = ([lv[n - 1]; 17], [0u16; 17]);
                    wb[..=r].copy_from_slice(&lv[*i - 1..n]);
                    lb[..=r].copy_from_slice(&len[*i - 1..n]);
                    q = L::pack16(&wb, &lb, 1, m, q, out, k);
                    lm = long16(&lb, 1, long);
                }
                if m & lm != 0 {
                    q = split_long(t, out, q0, q);
                }
                *i += 16;
            }
        }
    }
    q
}

/// The bits of the segments ending at knots `i .. i + 16` whose length code is above `long`:
/// two saturating subtractions and a byte mask (SSE2, which every x86-64 has).
#[inline(always)]
fn long16(len: &[u16], i: usize, long: u16) -> u32 {
    use std::arch::x86_64::{
        __m128i, _mm_cmpeq_epi16, _mm_loadu_si128, _mm_movemask_epi8, _mm_packs_epi16, _mm_set1_epi16, _mm_setzero_si128, _mm_subs_epu16,
    };
    let w: &[u16; 16] = len[i..i + 16].try_into().expect("a window");
    let p = w.as_ptr() as *const __m128i;
    // SAFETY: SSE2 is part of x86-64; `w` holds the 32 bytes read.
    unsafe {
        let (t, z) = (_mm_set1_epi16(long as i16), _mm_setzero_si128());
        // Lanes at or below `long` subtract to zero: all ones after the compare.
        let at_most = |v: __m128i| _mm_cmpeq_epi16(_mm_subs_epu16(v, t), z);
        let m = _mm_movemask_epi8(_mm_packs_epi16(at_most(_mm_loadu_si128(p)), at_most(_mm_loadu_si128(p.add(1)))));
        !(m as u32) & 0xffff
    }
}

/// The segments `q0 .. q` of `out` (at most 16) with each long one that is not thin in its
/// [`pieces`], as [`super::Pre::push`] composites them (the same entries and lengths, in
/// order); the new count.
#[inline(always)]
fn split_long(t: &LevelEntries, out: &mut Batch<'_>, q0: usize, q: usize) -> usize {
    let long = |s: usize| out.len[s] > SPLIT_X && pieces(out.len[s], t.entries()[(out.entry[s] >> 4) as usize][3]) > 1;
    // Rare: most segments are shorter than SPLIT_X reference lengths.
    let Some(first) = (q0..q).find(|&s| long(s)) else { return q };
    let (mut e, mut l) = ([0u32; 16], [0f32; 16]);
    let n = q - first;
    e[..n].copy_from_slice(&out.entry[first..q]);
    l[..n].copy_from_slice(&out.len[first..q]);
    let mut w = first;
    for (&e, &x) in e[..n].iter().zip(&l[..n]) {
        let p = (e >> 4) as usize;
        let k = pieces(x, t.entries()[p][3]);
        if k == 1 {
            (out.entry[w], out.len[w]) = (e, x);
            w += 1;
            continue;
        }
        let ((i, j), xk) = (levels_of(p), x / k as f32);
        let mut a = i;
        for r in 1..=k {
            let b = piece_level(i, j, r, k);
            (out.entry[w], out.len[w]) = ((pair(a, b) as u32) << 4, xk);
            (a, w) = (b, w + 1);
        }
    }
    w
}

/// One batch of the lanes' walk: each of the `W` lanes gathers at least [`ROUND`] segments
/// into its part of the scratch, going on with its pixel (`cur[j]`, from knot `next[j]`) and
/// then taking the next pixels of `px` (from `*k`), until it has them or the pixels end. A
/// pixel whose knots end in the batch gets an event where its segments end in the lane (bit
/// `j` of `ev_at[q]`, its index at `ev_px[j * EVENTS + q]`): there, its lane's composite is
/// its result, and the lane starts anew. A new pixel without a segment gets its result,
/// clear, at once. Each lane's number of segments.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
unsafe fn fill_batch<const W: usize, L: Lanes<W>>(
    t: &LevelEntries,
    iv: Option<&ClearMask16>,
    px: &[LevelPixel<'_>],
    out: &mut [Rgba],
    cur: &mut [usize; W],
    next: &mut [usize; W],
    k: &mut usize,
    scratch: &mut LaneScratch,
) -> [i32; W] {
    let mut count = [0i32; W];
    for j in 0..W {
        let lane = j * LANE..(j + 1) * LANE;
        let mut batch = Batch {
            entry: (&mut scratch.entry[lane.clone()]).try_into().expect("a lane"),
            len: (&mut scratch.len[lane]).try_into().expect("a lane"),
        };
        let mut q = 0;
        loop {
            let fresh = cur[j] == IDLE;
            if fresh {
                if *k == px.len() {
                    break;
                }
                *k += 1;
                if px[*k - 1].n < 2 {
                    out[*k - 1] = [0.0; 4];
                    continue;
                }
                cur[j] = *k - 1;
                next[j] = 1;
            }
            let p = &px[cur[j]];
            let q0 = q;
            q = gather::<W, L>(t, iv, p.levels, p.lengths, p.n, &mut next[j], q, &mut batch, t.code_to_depth);
            if next[j] >= p.n {
                if fresh && q == q0 {
                    out[cur[j]] = [0.0; 4];
                } else {
                    scratch.ev_at[q] |= 1 << j;
                    scratch.ev_px[j * EVENTS + q] = cur[j] as u32;
                }
                cur[j] = IDLE;
            }
            if q >= ROUND {
                break;
            }
        }
        count[j] = q as i32;
    }
    count
}

// (No closures in the walk: a closure is a function of its own, compiled without the entry
// point's instructions, and the intrinsics in it would not be inlined.)

/// [`crate::tf::levels::exp_neg`] in every lane: the same operations (inputs are not NaN).
#[inline(always)]
unsafe fn exp_neg<const W: usize, L: Lanes<W>>(x: L::F) -> L::F {
    const C: [f32; 5] = crate::tf::levels::EXP_NEG_POLY;
    let c = L::min(L::max(x, L::splat(0.0)), L::splat(87.0));
    let y = L::mul(L::neg(c), L::splat(std::f32::consts::LOG2_E));
    let n = L::floor(L::add(y, L::splat(0.5)));
    let f = L::sub(y, n);
    let mut p = L::mul(f, L::splat(C[4]));
    for k in (0..4).rev() {
        p = L::mul(f, L::add(L::splat(C[k]), p));
    }
    L::mul(L::add(L::splat(1.0), p), L::pow2(n))
}

/// The lengths of steps `s .. s + W` of every lane (lane `j`'s at `lens[j · LANE + s ..]`),
/// one vector per step.
#[inline(always)]
unsafe fn lengths<const W: usize, L: Lanes<W>>(lens: *const f32, s: usize) -> [L::F; W] {
    let mut r = [L::splat(0.0); W];
    for (j, r) in r.iter_mut().enumerate() {
        // SAFETY: the caller's (s + W ≤ LANE in each lane's part).
        *r = L::load(lens.add(j * LANE + s));
    }
    L::transpose(r)
}

/// The level-pair entries (16 bytes each) of step `s` of every lane (lane `j`'s byte offset at
/// `entries[j · LANE + s]`), by channel ([`Lanes::channels`]).
#[inline(always)]
unsafe fn entries_at<const W: usize, L: Lanes<W>>(table: *const u8, entries: *const u32, s: usize) -> [L::F; 4] {
    let mut e = [_mm_setzero_ps(); W];
    for (j, e) in e.iter_mut().enumerate() {
        // SAFETY: the caller's (s < LANE; every offset is an entry's in the table).
        *e = _mm_loadu_ps(table.add(*entries.add(j * LANE + s) as usize) as *const f32);
    }
    L::channels(e)
}

/// The lanes' composites (premultiplied colour, then transmittance) as arrays.
#[inline(always)]
unsafe fn state<const W: usize, L: Lanes<W>>(v: [L::F; 4]) -> [[f32; W]; 4] {
    let mut c = [[0.0f32; W]; 4];
    for i in 0..4 {
        L::store(v[i], &mut c[i]);
    }
    c
}

/// The composites `v` with those of lanes `m` started anew (a lane's pixel ended and handed
/// it over): colour 0, transmittance 1.
#[inline(always)]
unsafe fn restart<const W: usize, L: Lanes<W>>(m: u32, v: [L::F; 4]) -> [L::F; 4] {
    let (lanes, zero) = (L::bits(m), L::splat(0.0));
    [
        L::select(lanes, zero, v[0]),
        L::select(lanes, zero, v[1]),
        L::select(lanes, zero, v[2]),
        L::select(lanes, L::splat(1.0), v[3]),
    ]
}

/// The pixels `px` (none blank, one level per knot), `W` at a time, one per lane: in each
/// batch every lane gathers at least [`ROUND`] of its segments that are not clear
/// ([`fill_batch`]: its pixel's, then the next pixels'), then the lanes composite theirs
/// step by step together ([`super::composite_step`] on each lane: the same result as the
/// pixel alone, bit for bit). A lane whose pixel ends hands its result to `out` and starts
/// the next pixel where the last one's segments end; batches repeat while pixels are left.
#[inline(always)]
pub(super) unsafe fn render<const W: usize, L: Lanes<W>>(
    t: &LevelEntries,
    px: &[LevelPixel<'_>],
    scratch: &mut LaneScratch,
    out: &mut [Rgba],
) {
    assert!(out.len() >= px.len());
    scratch.fit(W * LANE, W * EVENTS);
    let iv = t.intervals.map(|iv| iv.mask16());
    let table = t.entries().as_ptr() as *const u8;
    let (zero, one, opaque) = (L::splat(0.0), L::splat(1.0), L::splat(OPAQUE_T as f32));
    let (mut tr_front, mut cr, mut cg, mut cb) = (one, zero, zero, zero);
    let (mut cur, mut next, mut k) = ([IDLE; W], [1usize; W], 0);
    loop {
        let count = fill_batch::<W, L>(t, iv.as_ref(), px, out, &mut cur, &mut next, &mut k, scratch);
        let steps = *count.iter().max().expect("lanes") as usize;
        let counts = L::load_counts(&count);
        let entries = scratch.entry.as_ptr();
        let lens = scratch.len.as_ptr();
        // The lengths of `W` steps at a time, one vector per step (lane j: its segment's).
        let mut by_step = [zero; W];
        for s in 0..=steps {
            let m = scratch.ev_at[s];
            if m != 0 {
                scratch.ev_at[s] = 0;
                emit(&state::<W, L>([cr, cg, cb, tr_front]), m, s, &scratch.ev_px, out);
                [cr, cg, cb, tr_front] = restart::<W, L>(m, [cr, cg, cb, tr_front]);
            }
            if s == steps {
                break;
            }
            if s % W == 0 {
                // SAFETY: s + W ≤ LANE (a batch is under ROUND + 16 segments).
                by_step = lengths::<W, L>(lens, s);
            }
            // The lanes with a segment here, and those of them not yet opaque.
            let has = L::above(counts, s as i32);
            let on = L::and_at_least(has, tr_front, opaque);
            // SAFETY: s < LANE; every offset in the scratch is an entry's in the table
            // (`LaneScratch::entry`).
            let [r, g, b, tau] = entries_at::<W, L>(table, entries, s);
            let len = by_step[s % W];
            // A lane without a segment here gets an optical depth of zero, a lane that is
            // opaque a transmittance of one; and both a weight of zero: they change nothing.
            // (The opacity test is not made before the exponential, which would then wait
            // for the previous step.)
            let x = L::mul_where(has, tau, len);
            let tr = L::select(on, exp_neg::<W, L>(x), one);
            let w = L::mul_where(on, tr_front, L::sub(one, tr));
            cr = L::add(cr, L::mul(w, r));
            cg = L::add(cg, L::mul(w, g));
            cb = L::add(cb, L::mul(w, b));
            tr_front = L::mul(tr_front, tr);
        }
        let c = state::<W, L>([cr, cg, cb, tr_front]);
        let m = opaque_lanes(&mut cur, &c[3], &mut scratch.ev_px);
        if m != 0 {
            emit(&c, m, 0, &scratch.ev_px, out);
            [cr, cg, cb, tr_front] = restart::<W, L>(m, [cr, cg, cb, tr_front]);
        }
        if k == px.len() && cur.iter().all(|&c| c == IDLE) {
            break;
        }
    }
}
