//! What the vector loops share: the CPU tests, the cap on them, and the left-pack table.
//!
//! Every vector path has a scalar reference it equals bit for bit (tested). [`limit`] caps the
//! paths a process uses (the bindings set it from `PIXELRAY_SIMD=scalar|avx2|avx512`; the
//! core's own unit tests read that variable too), so that each path can be run on a CPU that
//! has a wider one.

use std::sync::atomic::{AtomicU8, Ordering};

/// The widest vector instructions a loop may use here (asked once per render).
#[derive(Clone, Copy, PartialEq, Eq, Debug, PartialOrd, Ord)]
pub enum Simd {
    /// Neither of the two below.
    Scalar = 0,
    /// AVX2: eight 32-bit lanes.
    Avx2 = 1,
    /// AVX-512 (the foundation, with AVX2): sixteen 32-bit lanes.
    Avx512 = 2,
}

/// The cap [`limit`] set (`u8::MAX`: none yet).
static LIMIT: AtomicU8 = AtomicU8::new(u8::MAX);

/// Use no vector instructions wider than `s` from now on (in this process).
pub fn limit(s: Simd) {
    LIMIT.store(s as u8, Ordering::Relaxed);
}

fn cap() -> u8 {
    #[cfg(test)]
    {
        static FROM_ENV: std::sync::Once = std::sync::Once::new();
        FROM_ENV.call_once(|| {
            if let Ok(v) = std::env::var("PIXELRAY_SIMD") {
                limit(Simd::parse(&v).expect("PIXELRAY_SIMD"));
            }
        });
    }
    LIMIT.load(Ordering::Relaxed)
}

/// What this CPU has, whatever the cap.
fn cpu() -> Simd {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") && std::arch::is_x86_feature_detected!("avx2") {
            return Simd::Avx512;
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            return Simd::Avx2;
        }
    }
    Simd::Scalar
}

/// Whether the loops may use AVX2 (asked once per render or volume, not per pixel).
pub(crate) fn avx2() -> bool {
    Simd::detect() >= Simd::Avx2
}

impl Simd {
    pub const ALL: [Simd; 3] = [Simd::Scalar, Simd::Avx2, Simd::Avx512];
    pub fn name(self) -> &'static str {
        match self {
            Simd::Scalar => "scalar",
            Simd::Avx2 => "avx2",
            Simd::Avx512 => "avx512",
        }
    }
    pub fn parse(s: &str) -> crate::Result<Self> {
        Self::ALL
            .iter()
            .copied()
            .find(|m| m.name() == s)
            .ok_or_else(|| crate::Error::InvalidParameter(format!("unknown SIMD level '{s}' (expected scalar, avx2 or avx512)")))
    }
    /// What the loops use: this CPU's widest, under the cap.
    pub fn detect() -> Self {
        let top = cpu();
        match cap() {
            0 => Simd::Scalar,
            1 => top.min(Simd::Avx2),
            _ => top,
        }
    }
    /// The levels the loops can run here, narrowest first (tests compare each with the
    /// scalar one), and those they cannot (reported by the tests that skip them).
    #[cfg(test)]
    pub fn available() -> Vec<Self> {
        let top = Self::detect();
        let (run, skip): (Vec<Simd>, Vec<Simd>) = Self::ALL.into_iter().partition(|&s| s <= top);
        if !skip.is_empty() {
            let names: Vec<&str> = skip.iter().map(|s| s.name()).collect();
            eprintln!("lanes: skipping {} (not on this CPU, or PIXELRAY_SIMD caps it)", names.join(", "));
        }
        run
    }
}

/// For each 8-bit mask, the lanes whose bits are set, lowest first (then zeros): the
/// permutation (`_mm256_permutevar8x32_*`) that packs them to the front.
#[cfg(target_arch = "x86_64")]
pub(crate) static PACK: [[u8; 8]; 256] = {
    let mut t = [[0u8; 8]; 256];
    let mut m = 0;
    while m < 256 {
        let (mut b, mut q) = (0, 0);
        while b < 8 {
            if m & (1 << b) != 0 {
                t[m][q] = b as u8;
                q += 1;
            }
            b += 1;
        }
        m += 1;
    }
    t
};

#[cfg(all(test, target_arch = "x86_64"))]
mod tests {
    #[test]
    fn each_mask_packs_its_set_lanes_in_order() {
        for m in 0..256usize {
            let set: Vec<u8> = (0..8).filter(|b| m & (1 << b) != 0).collect();
            assert_eq!(&super::PACK[m][..set.len()], &set[..], "mask {m:08b}");
            assert!(super::PACK[m][set.len()..].iter().all(|&v| v == 0));
        }
    }
}
