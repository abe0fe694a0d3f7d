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
    /// The widest this CPU runs (AVX-512 where it has AVX-512F, AVX2 and POPCNT, AVX2 where it
    /// has AVX2 and POPCNT: the explicit loops of both widths use POPCNT too, and the AVX-512
    /// width takes some explicit AVX2 loops).
    pub fn detect() -> Vectors {
        #[cfg(target_arch = "x86_64")]
        {
            let popcnt = std::is_x86_feature_detected!("popcnt");
            let avx2 = std::is_x86_feature_detected!("avx2") && popcnt;
            if std::is_x86_feature_detected!("avx512f") && avx2 {
                return Vectors::Avx512;
            }
            if avx2 {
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

    /// The width of the force loop's explicit pair loop in the step loop built for this width:
    /// this width, except AVX-512 on an AMD CPU, which takes the AVX2 pair loop. That loop loads
    /// a pair's values with scalar loads, where the AVX-512 one gathers eight at a time, and on
    /// an AMD EPYC of the Zen 5 family the AVX-512 pair loop took 1.5x the AVX2 one's time (on
    /// Intel's Sapphire Rapids the gathers were the faster; docs/BENCHMARK.md). Both give the
    /// same bits, so the choice changes the speed alone.
    pub fn pair_width(self) -> Vectors {
        if self == Vectors::Avx512 && amd() {
            Vectors::Avx2
        } else {
            self
        }
    }

    /// Every width this CPU runs, narrowest first.
    pub fn available() -> Vec<Vectors> {
        [Vectors::Baseline, Vectors::Avx2, Vectors::Avx512]
            .into_iter()
            .filter(|v| v.runs())
            .collect()
    }
}

/// Whether the CPU is AMD's (its CPUID vendor string is "AuthenticAMD").
fn amd() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        let id = std::arch::x86_64::__cpuid(0);
        let vendor = [id.ebx, id.edx, id.ecx].map(u32::to_le_bytes);
        vendor.concat() == b"AuthenticAMD"
    }
    #[cfg(not(target_arch = "x86_64"))]
    false
}
