//! What the vector loops share: the CPU tests and the left-pack table.

/// Whether the CPU has AVX2 (asked once per render or volume, not per pixel).
pub(crate) fn avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// The widest vector instructions a loop may use here (asked once per render).
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub(crate) enum Simd {
    /// Neither of the two below.
    Scalar,
    /// AVX2: eight 32-bit lanes.
    Avx2,
    /// AVX-512 (the foundation, with AVX2): sixteen 32-bit lanes.
    Avx512,
}

impl Simd {
    /// What this CPU has.
    pub fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx512f") && avx2() {
            return Simd::Avx512;
        }
        if avx2() {
            Simd::Avx2
        } else {
            Simd::Scalar
        }
    }
    /// The levels this CPU can run, narrowest first (tests compare each with the scalar one).
    #[cfg(test)]
    pub fn available() -> Vec<Self> {
        let top = Self::detect();
        [Simd::Scalar, Simd::Avx2, Simd::Avx512]
            .into_iter()
            .filter(|&s| s as u8 <= top as u8)
            .collect()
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
