//! What the explicit vector loops share: for AVX-512 (`forces/avx512.rs`,
//! `neighbors/avx512.rs`) lane masks and the minimum image lane by lane; for AVX2 ([`avx2`]:
//! `forces/avx2.rs`, `neighbors/avx2.rs`) the minimum image and the table that packs kept lanes.
//! Whether the CPU runs them is [`Vectors::runs`].
//!
//! [`Vectors::runs`]: crate::Vectors::runs

pub(crate) mod avx2;

use std::arch::x86_64::*;

/// Lanes of one vector of doubles.
pub(crate) const LANES: usize = 8;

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
