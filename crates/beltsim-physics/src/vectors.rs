//! The vector widths the kernel is built for, and which of them the CPU runs.

/// Vector width the step loop is built for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Vectors {
    /// The x86-64 baseline (SSE2: 2 doubles), or the only build on other architectures.
    Baseline,
    /// AVX2: 4 doubles.
    Avx2,
    /// AVX-512F: 8 doubles.
    Avx512,
}

impl Vectors {
    /// The widest this CPU runs (AVX-512 where it has AVX-512F and POPCNT, AVX2 where it has
    /// AVX2 and POPCNT: the explicit loops of both widths use POPCNT too).
    pub fn detect() -> Vectors {
        #[cfg(target_arch = "x86_64")]
        {
            let popcnt = std::is_x86_feature_detected!("popcnt");
            if std::is_x86_feature_detected!("avx512f") && popcnt {
                return Vectors::Avx512;
            }
            if std::is_x86_feature_detected!("avx2") && popcnt {
                return Vectors::Avx2;
            }
        }
        Vectors::Baseline
    }

    /// Whether this CPU runs this width: the features of its builds of the step loop and of
    /// its explicit loops.
    #[inline]
    pub fn runs(self) -> bool {
        self <= Vectors::detect()
    }

    /// Every width this CPU runs, narrowest first.
    pub fn available() -> Vec<Vectors> {
        [Vectors::Baseline, Vectors::Avx2, Vectors::Avx512]
            .into_iter()
            .filter(|v| v.runs())
            .collect()
    }
}
