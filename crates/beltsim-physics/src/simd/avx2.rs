//! What the explicit AVX2 loops share (`forces/avx2.rs`, `neighbors/avx2.rs`): the minimum
//! image lane by lane and the table that packs the kept lanes of a vector to its front (AVX2 has
//! no compress).

use std::arch::x86_64::*;

/// Lanes of one AVX2 vector of doubles.
pub(crate) const LANES: usize = 4;

/// For each pattern of kept lanes (bit l for lane l, as `_mm256_movemask_pd` gives it), the
/// kept lanes in order, packed to the front (the entries past them are never kept).
pub(crate) const PACK: [[u32; 4]; 16] = {
    let mut t = [[0u32; 4]; 16];
    let mut m = 0;
    while m < 16 {
        let mut at = 0;
        let mut l = 0;
        while l < 4 {
            if m & (1 << l) != 0 {
                t[m][at] = l as u32;
                at += 1;
            }
            l += 1;
        }
        m += 1;
    }
    t
};

/// The minimum image of `d` (m), lane by lane as [`crate::math::min_image`]: `d - width` where
/// `d > half`, else `d + width` where `d < -half` (`neg_half` = `-half`).
#[inline]
#[target_feature(enable = "avx2")]
pub(crate) fn min_image(d: __m256d, width: __m256d, half: __m256d, neg_half: __m256d) -> __m256d {
    let above = _mm256_cmp_pd::<_CMP_GT_OQ>(d, half);
    let below = _mm256_andnot_pd(above, _mm256_cmp_pd::<_CMP_LT_OQ>(d, neg_half));
    let d = _mm256_blendv_pd(d, _mm256_sub_pd(d, width), above);
    _mm256_blendv_pd(d, _mm256_add_pd(d, width), below)
}
