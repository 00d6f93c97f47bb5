//! The store's depth codes (docs/store-format.md): a knot's depth `t` is stored as the integer
//! code `round(t / quantum)` (ties to even), as the difference from the previous knot of the
//! same pixel (a pixel's first knot holds its absolute code). Knot lists come concatenated,
//! pixel after pixel, with each pixel's count.

use crate::{Error, Result};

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
    let mut out = Vec::with_capacity(d.len());
    let mut at = 0;
    for &c in counts {
        let mut code = 0i64;
        for &v in &d[at..at + c as usize] {
            code += v as i64;
            out.push((code as f64 * quantum) as f32);
        }
        at += c as usize;
    }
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
    fn codes_out_of_the_dtype_and_wrong_counts_are_errors() {
        assert!(encode_depths(&[5000.0], &[1], 0.0625, 65535).is_err());
        assert!(encode_depths(&[-1.0], &[1], 0.0625, 65535).is_err());
        assert!(encode_depths(&[1.0, 2.0], &[1], 0.0625, 65535).is_err());
        assert!(decode_depths(&[1], &[2], 0.5).is_err());
        assert!(encode_depths(&[1.0], &[1], 0.0, 65535).is_err());
    }
}
