//! The store's depth codes (docs/store-format.md): a knot's depth `t` is stored as the integer
//! code `round(t / quantum)` (ties to even), as the difference from the previous knot of the
//! same pixel (a pixel's first knot holds its absolute code). Knot lists come concatenated,
//! pixel after pixel, with each pixel's count.

use crate::spline::Knot;
use crate::{Error, Result};
use rayon::prelude::*;

fn check_counts(n: usize, counts: &[u32]) -> Result<()> {
    let total: u64 = counts.iter().map(|&c| c as u64).sum();
    if total != n as u64 {
        return Err(Error::InvalidParameter(format!("the counts hold {total} knots, the list {n}")));
    }
    Ok(())
}

/// The codes of depths `t` (pixels' lists of `counts` knots each, in increasing t), or an
/// error where a code falls outside `0..=max_code` (the stored dtype's range).
pub fn encode_depths(t: &[f32], counts: &[u32], quantum: f64, max_code: u64) -> Result<Vec<u32>> {
    check_counts(t.len(), counts)?;
    if quantum.is_nan() || quantum <= 0.0 {
        return Err(Error::InvalidParameter(format!("depth quantum {quantum} must be positive")));
    }
    let mut out = Vec::with_capacity(t.len());
    let mut at = 0;
    let mut worst = (0i64, 0i64);
    for &c in counts {
        let mut prev = 0i64;
        for &v in &t[at..at + c as usize] {
            let code = (v as f64 / quantum).round_ties_even() as i64;
            worst = (worst.0.min(code), worst.1.max(code));
            // A list in increasing t gives non-negative differences; the stored dtype is unsigned.
            out.push((code - prev) as u32);
            prev = code;
        }
        at += c as usize;
    }
    if worst.0 < 0 || worst.1 as u64 > max_code {
        return Err(Error::InvalidParameter("depth codes do not fit the depth dtype".into()));
    }
    Ok(out)
}

/// The depths of codes `d` (as [`encode_depths`] makes them): `code × quantum`, in f32.
pub fn decode_depths(d: &[u32], counts: &[u32], quantum: f64) -> Result<Vec<f32>> {
    check_counts(d.len(), counts)?;
    let mut out = vec![0.0; d.len()];
    each_depth(d, counts, quantum, |j, t| out[j] = t);
    Ok(out)
}

/// The depth of every code of `d` along the pixels' lists (`counts`, which hold them all):
/// `put(j, Σ d × quantum)` for code `j`, in f32.
#[inline(always)]
fn each_depth<D: Copy + Into<u32>>(d: &[D], counts: &[u32], quantum: f64, mut put: impl FnMut(usize, f32)) {
    let mut at = 0;
    for &c in counts {
        let mut code = 0i64;
        for (j, &v) in d[at..at + c as usize].iter().enumerate() {
            code += v.into() as i64;
            put(at + j, (code as f64 * quantum) as f32);
        }
        at += c as usize;
    }
}

/// Knots per block of pixels that [`decode_knots`] decodes as one parallel task.
const DECODE_BLOCK: usize = 1 << 16;

/// A view's knots from the store's codes, as [`decode_depths`] and the scalar codes give them:
/// depth `Σ d × quantum` along each pixel's list, scalar `s × (1 / (2^bits − 1))` (both in
/// f32 as those give them), pixel after pixel as `counts` say. Blocks of pixels are decoded in
/// parallel, in one pass over the codes.
pub fn decode_knots<D, S>(d: &[D], s: &[S], counts: &[u32], quantum: f64, scalar_bits: u32) -> Result<Vec<Knot>>
where
    D: Copy + Into<u32> + Sync,
    S: Copy + Into<f32> + Sync,
{
    check_counts(d.len(), counts)?;
    if s.len() != d.len() {
        return Err(Error::InvalidParameter(format!(
            "{} scalar codes for {} depth codes",
            s.len(),
            d.len()
        )));
    }
    if !(1..=16).contains(&scalar_bits) {
        return Err(Error::InvalidParameter(format!("scalar bits {scalar_bits} must be 1..16")));
    }
    let scale = (1.0 / ((1u32 << scalar_bits) - 1) as f64) as f32;
    // Blocks of whole pixels, about DECODE_BLOCK knots each: (first pixel, first knot).
    let mut starts = vec![(0usize, 0usize)];
    let (mut k, mut since) = (0usize, 0usize);
    for (p, &c) in counts.iter().enumerate() {
        if since >= DECODE_BLOCK {
            starts.push((p, k));
            since = 0;
        }
        k += c as usize;
        since += c as usize;
    }
    starts.push((counts.len(), k));
    let mut out = vec![Knot { t: 0.0, s: 0.0 }; d.len()];
    let mut blocks = Vec::with_capacity(starts.len());
    let mut rest = &mut out[..];
    for w in starts.windows(2) {
        let (head, tail) = rest.split_at_mut(w[1].1 - w[0].1);
        blocks.push((w[0], w[1].0, head));
        rest = tail;
    }
    blocks.into_par_iter().for_each(|((p0, k0), p1, o)| {
        let (d, s) = (&d[k0..k0 + o.len()], &s[k0..k0 + o.len()]);
        each_depth(d, &counts[p0..p1], quantum, |j, t| o[j] = Knot { t, s: s[j].into() * scale });
    });
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn depths_round_trip_to_their_nearest_codes_per_pixel() {
        let q = 0.0625;
        let counts = [3u32, 0, 1, 4];
        let t = [0.1f32, 0.2, 3.0, 7.03125, 0.0, 0.03125, 0.09375, 100.0];
        let d = encode_depths(&t, &counts, q, 65535).unwrap();
        // Firsts absolute, then differences; 0.03125 / q = 0.5 and 0.09375 / q = 1.5 round to even.
        assert_eq!(d, vec![2, 1, 45, 112, 0, 0, 2, 1598]);
        let back = decode_depths(&d, &counts, q).unwrap();
        for (a, b) in t.iter().zip(&back) {
            assert!((a - b).abs() <= (q / 2.0) as f32 + 1e-6, "{a} {b}");
        }
        assert_eq!(encode_depths(&back, &counts, q, 65535).unwrap(), d);
    }

    #[test]
    fn knots_decode_in_blocks_as_depths_and_scalars_alone() {
        // Enough pixels for several parallel blocks, of uneven counts (some empty).
        let counts: Vec<u32> = (0..20_000u32).map(|p| (p * 7919) % 23).collect();
        let k: usize = counts.iter().map(|&c| c as usize).sum();
        assert!(k > 3 * DECODE_BLOCK);
        let d: Vec<u16> = (0..k).map(|i| (i * 31 % 97) as u16).collect();
        let s8: Vec<u8> = (0..k).map(|i| (i * 13 % 256) as u8).collect();
        let s16: Vec<u16> = (0..k).map(|i| (i * 4099 % 65536) as u16).collect();
        let q = 0.0390625;
        let t = decode_depths(&d.iter().map(|&v| v as u32).collect::<Vec<_>>(), &counts, q).unwrap();
        for (bits, knots) in [
            (8, decode_knots(&d, &s8, &counts, q, 8).unwrap()),
            (16, decode_knots(&d, &s16, &counts, q, 16).unwrap()),
        ] {
            let scale = (1.0 / ((1u32 << bits) - 1) as f64) as f32;
            for (i, kn) in knots.iter().enumerate() {
                let code = if bits == 8 { s8[i] as f32 } else { s16[i] as f32 };
                assert_eq!((kn.t, kn.s), (t[i], code * scale), "knot {i} of {bits}-bit codes");
            }
        }
        assert!(decode_knots(&d[1..], &s8[1..], &counts, q, 8).is_err());
        assert!(decode_knots(&d, &s8[1..], &counts, q, 8).is_err());
    }

    #[test]
    fn codes_out_of_the_dtype_and_wrong_counts_are_errors() {
        assert!(encode_depths(&[5000.0], &[1], 0.0625, 65535).is_err());
        assert!(encode_depths(&[-1.0], &[1], 0.0625, 65535).is_err());
        assert!(encode_depths(&[1.0, 2.0], &[1], 0.0625, 65535).is_err());
        assert!(decode_depths(&[1], &[2], 0.5).is_err());
        assert!(encode_depths(&[1.0], &[1], 0.0, 65535).is_err());
    }
}
