//! The threads the core's parallel loops run on, per process.

use pyo3::prelude::*;
use std::sync::{Arc, Mutex};

/// This process's threads, with the id of the process that made them.
static POOL: Mutex<Option<(u32, Arc<rayon::ThreadPool>)>> = Mutex::new(None);

/// The threads of this process: made anew in a forked child, which has none of its parent's
/// threads (rayon's global pool would wait for ever there on threads that do not exist: a
/// worker forked after its parent read or rendered a view must still read and render).
fn pool() -> Option<Arc<rayon::ThreadPool>> {
    let pid = std::process::id();
    let mut g = POOL.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((p, tp)) = g.as_ref() {
        if *p == pid {
            return Some(tp.clone());
        }
    }
    // A parent's pool: its threads are not in this process, so it is never dropped (which
    // would wait for them).
    if let Some(old) = g.take() {
        std::mem::forget(old);
    }
    let tp = Arc::new(rayon::ThreadPoolBuilder::new().thread_name(|i| format!("pixelray-{i}")).build().ok()?);
    *g = Some((pid, tp.clone()));
    Some(tp)
}

/// `f` without the GIL (`Python::detach`), its parallel loops on this process's threads
/// ([`pool`]; on rayon's global pool should those not start).
pub fn detach<T: Send>(py: Python<'_>, f: impl FnOnce() -> T + Send) -> T {
    match pool() {
        Some(tp) => py.detach(|| tp.install(f)),
        None => py.detach(f),
    }
}
