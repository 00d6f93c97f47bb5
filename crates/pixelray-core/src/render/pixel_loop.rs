//! The one per-pixel loop of the spline modes (segments front to back, RLS runs with gaps),
//! and its lanes over sixteen pixels at a time.

use super::*;

/// The one per-pixel loop of the spline modes: segments front to back, RLS runs with gaps.
pub(super) fn run<A: FastPaths, P: OutPixel>(
    mm: &MmPri,
    ls: &LsPri,
    rls: Option<&RlsPri>,
    off: Option<&[u64]>,
    levels: Option<LevelView>,
    make: impl Fn() -> A + Sync,
    out: &mut [P],
) {
    let n = mm.image_px;
    let (counts, knots, starts) = match rls {
        Some(r) => (&r.counts, &r.knots, Some(&r.run_start)),
        None => (&ls.counts, &ls.knots, None),
    };
    let computed;
    let off = match off {
        Some(o) if o.len() == counts.len() => o,
        _ => {
            computed = knot_offsets(counts, n, ls.tile_px);
            &computed[..]
        }
    };
    if let (None, Some(lv)) = (starts, levels) {
        let lanes = make().lanes();
        if lanes > 0 {
            return run_lanes(lanes, mm, counts, off, lv, make, out);
        }
    }
    let one = |p: usize| {
        let v = mm.values[p];
        let (o, c) = (off[p] as usize, counts[p] as usize);
        if MmPri::is_empty_pixel(v) && c == 0 {
            P::CLEAR
        } else {
            P::from_rgba(pixel(
                v,
                &knots[o..o + c],
                starts.map(|st| &st[o..o + c]),
                levels.map(|l| (&l.knots[o..o + c], l.pixels[p], l.m, l.exact)),
                &make,
            ))
        }
    };
    if let Some((lv, (clear, blank))) = levels.and_then(|l| Some((l, make().blank_levels(l.m)?))) {
        // Sixteen pixels' tests at once: the empty ones clear and the blank ones blank on
        // their counts, MM pairs and level ranges; the others one by one.
        let blank = P::from_rgba(blank);
        out.par_chunks_mut(1024).enumerate().for_each(|(t, chunk)| {
            for (c, o16) in chunk.chunks_mut(16).enumerate() {
                let p = t * 1024 + 16 * c;
                if o16.len() < 16 {
                    for (j, o) in o16.iter_mut().enumerate() {
                        *o = one(p + j);
                    }
                    continue;
                }
                let (clear_px, blank_px) = classify16(counts, lv.pixels, &mm.values, &clear, p);
                for (j, o) in o16.iter_mut().enumerate() {
                    *o = if clear_px >> j & 1 == 1 {
                        P::CLEAR
                    } else if blank_px >> j & 1 == 1 {
                        blank
                    } else {
                        one(p + j)
                    };
                }
            }
        });
        return;
    }
    out.par_iter_mut().enumerate().for_each(|(p, px)| *px = one(p));
}

/// [`run`] on an LS-PRI's knot levels, `w` pixels at a time ([`FastPaths::render_lanes`]
/// on the pixels of a parallel task that are neither empty nor blank); the empty and blank
/// pixels one by one.
pub(super) fn run_lanes<A: FastPaths, P: OutPixel>(
    w: usize,
    mm: &MmPri,
    counts: &[u32],
    off: &[u64],
    lv: LevelView,
    make: impl Fn() -> A + Sync,
    out: &mut [P],
) {
    assert!((1..=MAX_LANES).contains(&w), "{w} lanes");
    // At least 512 pixels a task: a task makes its accumulator and asks its clear ranges once.
    let task = 64 * w.max(8);
    out.par_chunks_mut(task).enumerate().for_each_init(
        || {
            (
                make(),
                LaneScratch::default(),
                Vec::with_capacity(task),
                Vec::with_capacity(task),
                Vec::with_capacity(task),
            )
        },
        |(acc, scratch, px, slot, rgba), (t, pixels)| {
            px.clear();
            slot.clear();
            let push = |px: &mut Vec<_>, p: usize| {
                // The pixel's knots and up to 17 after them (other pixels'): the walk may
                // read a window of 16 segments past its last knot.
                let (a, n) = (off[p] as usize, counts[p] as usize);
                let end = lv.knots.len().min(a + n + 17);
                px.push(LevelPixel {
                    levels: &lv.knots[a..end],
                    lengths: &lv.lengths[a..end],
                    n,
                });
            };
            // Sixteen pixels at a time where the levels decide which to render: all clear,
            // then those rendered.
            let mut done = 0;
            if let (None, Some((clear, blank))) = (acc.clear_levels(), acc.blank_levels(lv.m)) {
                // Sixteen pixels' tests at once as in `run`: the empty ones clear and the
                // blank ones blank on their counts, MM pairs and level ranges; the others
                // asked one by one below.
                let blank = P::from_rgba(blank);
                for (c, o) in pixels.chunks_exact_mut(16).enumerate() {
                    let p = t * task + 16 * c;
                    let (clear_px, blank_px) = classify16(counts, lv.pixels, &mm.values, &clear, p);
                    for (j, o) in o.iter_mut().enumerate() {
                        if clear_px >> j & 1 == 1 {
                            *o = P::CLEAR;
                        } else if blank_px >> j & 1 == 1 {
                            *o = blank;
                        } else {
                            let v = mm.values[p + j];
                            match acc.blank(v, KnotRange::Levels(lv.pixels[p + j], lv.m)) {
                                Some(b) => *o = P::from_rgba(b),
                                None => {
                                    push(px, p + j);
                                    slot.push(16 * c + j);
                                }
                            }
                        }
                    }
                    done += 16;
                }
            }
            if let Some(clear) = acc.clear_levels() {
                for (c, o) in pixels.chunks_exact_mut(16).enumerate() {
                    let p = t * task + 16 * c;
                    let n: &[u32; 16] = counts[p..p + 16].try_into().expect("16 counts");
                    let r: &[[u8; 2]; 16] = lv.pixels[p..p + 16].try_into().expect("16 ranges");
                    let (two, open) = (at_least_two16(n), clear.not_clear_ranges(r));
                    let mut go = two & open;
                    // On a clear range, only an empty pixel is not blank.
                    let mut maybe = two & !open;
                    while maybe != 0 {
                        let b = maybe.trailing_zeros();
                        maybe &= maybe - 1;
                        go |= (MmPri::is_empty_pixel(mm.values[p + b as usize]) as u32) << b;
                    }
                    o.fill(P::CLEAR);
                    while go != 0 {
                        let b = go.trailing_zeros() as usize;
                        go &= go - 1;
                        push(px, p + b);
                        slot.push(16 * c + b);
                    }
                    done += 16;
                }
            }
            for (j, o) in pixels.iter_mut().enumerate().skip(done) {
                let p = t * task + j;
                let v = mm.values[p];
                if MmPri::is_empty_pixel(v) && counts[p] == 0 {
                    *o = P::CLEAR;
                } else if let Some(b) = acc.blank(v, KnotRange::Levels(lv.pixels[p], lv.m)) {
                    *o = P::from_rgba(b);
                } else {
                    push(px, p);
                    slot.push(j);
                }
            }
            if !px.is_empty() {
                rgba.clear();
                rgba.resize(px.len(), [0.0; 4]);
                acc.render_lanes(px, scratch, rgba);
                for (&j, &c) in slot.iter().zip(rgba.iter()) {
                    pixels[j] = P::from_rgba(c);
                }
            }
        },
    );
}

/// Pixels `p .. p + 16` sorted out at once on their knot counts, MM pairs and level ranges:
/// the bits of those clear (no knots, an empty pair) and of those blank (knots, and a range
/// `clear` leaves clear).
#[inline(always)]
fn classify16(counts: &[u32], ranges: &[[u8; 2]], pairs: &[[f32; 2]], clear: &ClearMask16, p: usize) -> (u32, u32) {
    let n: &[u32; 16] = counts[p..p + 16].try_into().expect("16 counts");
    let r: &[[u8; 2]; 16] = ranges[p..p + 16].try_into().expect("16 ranges");
    let v: &[[f32; 2]; 16] = pairs[p..p + 16].try_into().expect("16 pairs");
    let (none, empty) = (no_knots16(n), empty16(v));
    (none & empty, !none & !empty & !clear.not_clear_ranges(r) & 0xffff)
}

/// Of 16 knot counts, those of none (bit `j` for `c[j]`).
#[inline(always)]
pub(super) fn no_knots16(c: &[u32; 16]) -> u32 {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: SSE2 is part of x86-64; the loads read the 64 bytes of `c`.
    unsafe {
        use std::arch::x86_64::*;
        let zero = _mm_setzero_si128();
        let q: [__m128i; 4] = std::array::from_fn(|i| _mm_cmpeq_epi32(_mm_loadu_si128(c.as_ptr().add(4 * i) as *const __m128i), zero));
        let b = _mm_packs_epi16(_mm_packs_epi32(q[0], q[1]), _mm_packs_epi32(q[2], q[3]));
        _mm_movemask_epi8(b) as u32
    }
    #[cfg(not(target_arch = "x86_64"))]
    c.iter().enumerate().fold(0, |m, (j, &n)| m | (((n == 0) as u32) << j))
}

/// Of 16 MM pairs, the empty ones ([`MmPri::is_empty_pixel`]: not `lo ≤ hi`).
#[inline(always)]
pub(super) fn empty16(v: &[[f32; 2]; 16]) -> u32 {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: SSE2 is part of x86-64; the loads read the 128 bytes of `v`.
    unsafe {
        use std::arch::x86_64::*;
        let f = v.as_ptr() as *const f32;
        (0..4).fold(0, |m, g| {
            let (a, b) = (_mm_loadu_ps(f.add(8 * g)), _mm_loadu_ps(f.add(8 * g + 4)));
            // Four lows and four highs; an ordered `lo ≤ hi` is false for NaN.
            let le = _mm_cmple_ps(_mm_shuffle_ps::<0x88>(a, b), _mm_shuffle_ps::<0xdd>(a, b));
            m | ((!_mm_movemask_ps(le) as u32 & 0xf) << (4 * g))
        })
    }
    #[cfg(not(target_arch = "x86_64"))]
    v.iter()
        .enumerate()
        .fold(0, |m, (j, &p)| m | ((MmPri::is_empty_pixel(p) as u32) << j))
}

/// Of 16 knot counts, those of two knots or more (bit `j` for `c[j]`).
#[inline(always)]
pub(super) fn at_least_two16(c: &[u32; 16]) -> u32 {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: SSE2 is part of x86-64; the loads read the 64 bytes of `c`.
    unsafe {
        use std::arch::x86_64::*;
        let one = _mm_set1_epi32(1);
        // Counts are far below 2³¹: compared as signed.
        let q: [__m128i; 4] = std::array::from_fn(|i| _mm_cmpgt_epi32(_mm_loadu_si128(c.as_ptr().add(4 * i) as *const __m128i), one));
        let b = _mm_packs_epi16(_mm_packs_epi32(q[0], q[1]), _mm_packs_epi32(q[2], q[3]));
        _mm_movemask_epi8(b) as u32
    }
    #[cfg(not(target_arch = "x86_64"))]
    c.iter().enumerate().fold(0, |m, (j, &n)| m | (((n >= 2) as u32) << j))
}

/// One pixel of the loop: its segments front to back, RLS runs with gaps.
#[inline]
pub(super) fn pixel<A: FastPaths>(
    v: [f32; 2],
    k: &[Knot],
    starts: Option<&[u8]>,
    levels: Option<(&[u8], [u8; 2], usize, bool)>,
    make: &impl Fn() -> A,
) -> Rgba {
    let mut acc = make();
    let range = match levels {
        Some((_, r, m, _)) => KnotRange::Levels(r, m),
        None => KnotRange::Knots(k),
    };
    if let Some(c) = acc.blank(v, range) {
        return c;
    }
    match levels {
        Some((_, r, m, _)) => acc.begin_levels(v, k, r, m),
        None => acc.begin(v, k),
    }
    match (starts, levels) {
        (None, Some((lv, _, _, exact))) => {
            if exact {
                acc.run_exact_levels(k, lv);
            } else {
                acc.run_levels(k, lv);
            }
        }
        (None, None) => {
            acc.run(k);
        }
        (Some(st), Some((lv, _, _, exact))) => {
            acc.runs_levels(k, st, lv, exact);
        }
        (Some(st), None) => {
            for i in 1..k.len() {
                if st[i] != 0 {
                    if !acc.gap() {
                        break;
                    }
                    continue;
                }
                if !acc.segment(k[i - 1], k[i]) {
                    break;
                }
            }
        }
    }
    acc.finish()
}
