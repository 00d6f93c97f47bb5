//! A view's zstd chunks decoded together: on the core's threads, without the GIL, each into
//! its place in the arrays it fills (the store reader's fast path, `store/shards.py`).

use numpy::{PyArray1, PyArrayMethods};
use pyo3::buffer::PyBuffer;
use pyo3::prelude::*;
use rayon::prelude::*;

use crate::error::value_error;

/// Decode zstd frame `frames[i]` into bytes `[offset, offset + length)` of `dests[d]` for
/// `places[i] = (d, offset, length)` (`dests`: writable, contiguous `uint8` arrays; the
/// places of one array must not overlap). The indexes of the frames that are not one zstd
/// frame of exactly `length` bytes, in order (their places hold what was decoded).
#[pyfunction]
fn zstd_decode_into(
    py: Python<'_>, frames: Vec<PyBuffer<u8>>, dests: Vec<Bound<'_, PyArray1<u8>>>, places: Vec<(usize, usize, usize)>,
) -> PyResult<Vec<usize>> {
    if frames.len() != places.len() {
        return Err(value_error(format!("{} frames for {} places", frames.len(), places.len())));
    }
    let mut rw = Vec::with_capacity(dests.len());
    for d in &dests {
        rw.push(d.try_readwrite().map_err(|e| value_error(format!("a destination cannot be written: {e}")))?);
    }
    let mut whole = Vec::with_capacity(rw.len());
    for a in rw.iter_mut() {
        whole.push(Some(a.as_slice_mut().map_err(|_| value_error("destinations must be contiguous"))?));
    }
    // Each destination cut into its places, in offset order.
    let mut by_dest: Vec<Vec<(usize, usize, usize)>> = vec![Vec::new(); whole.len()];
    for (i, &(d, off, len)) in places.iter().enumerate() {
        by_dest.get_mut(d).ok_or_else(|| value_error(format!("place {i} names destination {d} of {}", whole.len())))?.push((off, len, i));
    }
    let mut jobs: Vec<(usize, &[u8], &mut [u8])> = Vec::with_capacity(frames.len());
    for (d, mut ps) in by_dest.into_iter().enumerate() {
        ps.sort_unstable();
        let mut rest = whole[d].take().expect("each destination once");
        let mut at = 0;
        for (off, len, i) in ps {
            if off < at || off - at > rest.len() || len > rest.len() - (off - at) {
                return Err(value_error(format!("place {i} overlaps another or lies outside its destination")));
            }
            let (_, tail) = rest.split_at_mut(off - at);
            let (mine, tail) = tail.split_at_mut(len);
            rest = tail;
            at = off + len;
            let f = &frames[i];
            if !f.is_c_contiguous() {
                return Err(value_error(format!("frame {i} is not contiguous")));
            }
            // SAFETY: a contiguous buffer of `len_bytes` bytes, which `frames` keeps alive (and
            // unchanged: the reader's bytes) until this function returns.
            let src = unsafe { std::slice::from_raw_parts(f.buf_ptr() as *const u8, f.len_bytes()) };
            jobs.push((i, src, mine));
        }
    }
    let mut bad: Vec<usize> = crate::threads::detach(py, || {
        jobs.into_par_iter()
            .map_init(
                || zstd::bulk::Decompressor::new().ok(),
                |z, (i, src, dst)| {
                    let ok = z.as_mut().is_some_and(|z| matches!(z.decompress_to_buffer(src, dst), Ok(n) if n == dst.len()));
                    (!ok).then_some(i)
                },
            )
            .flatten()
            .collect()
    });
    bad.sort_unstable();
    Ok(bad)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(zstd_decode_into, m)?)?;
    Ok(())
}
