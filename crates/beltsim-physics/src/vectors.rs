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
    /// The widest this CPU runs.
    pub fn detect() -> Vectors {
        #[cfg(target_arch = "x86_64")]
        {
            if std::is_x86_feature_detected!("avx512f") {
                return Vectors::Avx512;
            }
            if std::is_x86_feature_detected!("avx2") {
                return Vectors::Avx2;
            }
        }
        Vectors::Baseline
    }

    /// Every width this CPU runs, narrowest first.
    pub fn available() -> Vec<Vectors> {
        let widest = Vectors::detect();
        [Vectors::Baseline, Vectors::Avx2, Vectors::Avx512]
            .into_iter()
            .filter(|&v| v <= widest)
            .collect()
    }
}
