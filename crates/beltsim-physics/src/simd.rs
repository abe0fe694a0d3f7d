//! What the explicit vector loops share (`forces/avx512.rs`, `neighbors/avx512.rs`,
//! `forces/avx2.rs`): whether the CPU runs them, lane masks, and the minimum image lane by lane.

use std::arch::x86_64::*;

/// Lanes of one vector of doubles.
pub(crate) const LANES: usize = 8;

/// Whether the CPU runs the explicit AVX-512 loops (AVX-512F and POPCNT).
#[inline]
pub(crate) fn runs() -> bool {
    std::is_x86_feature_detected!("avx512f") && std::is_x86_feature_detected!("popcnt")
}

/// Whether the CPU runs the explicit AVX2 loops.
#[inline]
pub(crate) fn runs_avx2() -> bool {
    std::is_x86_feature_detected!("avx2")
}

/// The lanes `0..count` (all 8 where `count >= 8`) as a mask.
#[inline(always)]
pub(crate) fn lanes(count: usize) -> __mmask8 {
    if count >= LANES {
        0xff
    } else {
        ((1u32 << count) - 1) as __mmask8
    }
}

/// The minimum image of `d` (m), lane by lane as [`crate::math::min_image`]: `d - width` where
/// `d > half`, else `d + width` where `d < -half` (`neg_half` = `-half`).
#[inline]
#[target_feature(enable = "avx512f")]
pub(crate) fn min_image(d: __m512d, width: __m512d, half: __m512d, neg_half: __m512d) -> __m512d {
    let above = _mm512_cmp_pd_mask::<_CMP_GT_OQ>(d, half);
    let below = _mm512_cmp_pd_mask::<_CMP_LT_OQ>(d, neg_half) & !above;
    let d = _mm512_mask_sub_pd(d, above, d, width);
    _mm512_mask_add_pd(d, below, d, width)
}
