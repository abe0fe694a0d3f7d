//! The floating-point mode of the step loop: subnormals flushed to zero (FTZ/DAZ).
//!
//! The only module of the crate with `unsafe` code: two instructions that read and write this
//! thread's SSE control register.
#![allow(unsafe_code)]

/// Flushes subnormal numbers to zero while alive (x86-64: MXCSR FTZ|DAZ), restoring the
/// previous mode on drop. Gear's higher derivatives decay into subnormals during free flight,
/// where they would slow the step several-fold; their values there are below any tolerance.
/// On other architectures it does nothing.
pub(crate) struct FlushDenormals {
    /// MXCSR as it was before, restored on drop.
    #[cfg(target_arch = "x86_64")]
    saved: u32,
}

impl FlushDenormals {
    /// Switch FTZ and DAZ on for this thread until the guard is dropped.
    pub(crate) fn new() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            let mut saved: u32 = 0;
            // SAFETY: `stmxcsr`/`ldmxcsr` read and write this thread's SSE control register
            // through a valid pointer to a local; FTZ (bit 15) and DAZ (bit 6) change only
            // how subnormals are treated, and the old value is restored on drop.
            unsafe {
                std::arch::asm!("stmxcsr [{}]", in(reg) &mut saved, options(nostack));
                let new = saved | 0x8040;
                std::arch::asm!("ldmxcsr [{}]", in(reg) &new, options(nostack, readonly));
            }
            Self { saved }
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            Self {}
        }
    }
}

impl Drop for FlushDenormals {
    fn drop(&mut self) {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `ldmxcsr` reads a valid pointer to the value that `stmxcsr` read in `new`,
        // so it restores this thread's previous MXCSR.
        unsafe {
            std::arch::asm!("ldmxcsr [{}]", in(reg) &self.saved, options(nostack, readonly));
        }
    }
}
