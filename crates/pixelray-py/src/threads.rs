//! The threads the core's parallel loops run on: rayon's global pool in the process that
//! imported the module, a pool of their own in a process forked from it.

use pyo3::prelude::*;
use std::sync::{Arc, Mutex, OnceLock};

/// The process that imported the module ([`init`]), whose rayon global pool is its own.
static HOME: OnceLock<u32> = OnceLock::new();

/// Note this process as the one whose global pool the core's loops run on.
pub fn init() {
    HOME.get_or_init(std::process::id);
}

/// A forked process's threads, with the id of the process that made them.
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

/// `f` without the GIL (`Python::detach`), its parallel loops on rayon's global pool in the
/// importing process, on a pool of this process's own in a forked one ([`pool`]; the global
/// one should that not start).
pub fn detach<T: Send>(py: Python<'_>, f: impl FnOnce() -> T + Send) -> T {
    if HOME.get() == Some(&std::process::id()) {
        return py.detach(f);
    }
    match pool() {
        Some(tp) => py.detach(|| tp.install(f)),
        None => py.detach(f),
    }
}
