//! [`Column`]: a growable array whose first element sits on a 64-byte boundary.
//!
//! The step loop streams a dozen per-disc arrays at once (the scaled derivatives of both axes,
//! the forces, the per-disc constants) and the list's per-pair arrays, in vectors of up to 64
//! bytes. A `Vec` starts wherever the allocator puts it: 16 bytes past a boundary for the large
//! blocks glibc maps whole (above 128 kB, so every array at N = 20000), and at any multiple of
//! 16 bytes for the smaller ones; a vector load then spans two cache lines where it could have
//! read one. A column over-allocates by one line less one element and starts at the first
//! boundary inside its buffer, found with safe code alone (a pointer's `align_offset`); where
//! that cannot be had it starts at the buffer's start, which is only slower. The values, and so
//! every result, do not depend on where a column starts.

use std::ops::{Deref, DerefMut};

use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// Bytes a column's first element is aligned to: a cache line, one AVX-512 vector.
pub const ALIGN_BYTES: usize = 64;

/// A growable array of `T` that derefs to a slice starting on an [`ALIGN_BYTES`] boundary,
/// with the part of `Vec`'s interface the kernel uses. Growing past the capacity (or cloning)
/// allocates a new buffer and aligns again; nothing else allocates.
pub struct Column<T: Copy + Default = f64> {
    /// The storage, every element initialised: the column is `buf[start..start + len]`, and
    /// can grow to the buffer's end.
    buf: Vec<T>,
    /// Index in `buf` of the first element.
    start: usize,
    /// Elements in the column.
    len: usize,
}

impl<T: Copy + Default> Column<T> {
    /// Elements a buffer holds beyond the capacity asked for, for the start to move to a
    /// boundary.
    const PAD: usize = ALIGN_BYTES
        .div_ceil(std::mem::size_of::<T>())
        .saturating_sub(1);

    /// An empty column with room for `capacity` elements.
    pub fn with_capacity(capacity: usize) -> Self {
        let buf = vec![T::default(); capacity + Self::PAD];
        let start = aligned_start(&buf, Self::PAD);
        Self { buf, start, len: 0 }
    }

    /// `n` elements `T::default()` (zeros).
    pub fn zeros(n: usize) -> Self {
        let mut c = Self::with_capacity(n);
        c.len = n;
        c
    }

    /// A copy of `values`.
    pub fn from_slice(values: &[T]) -> Self {
        let mut c = Self::zeros(values.len());
        c.copy_from_slice(values);
        c
    }

    /// Elements the column holds without allocating.
    pub fn capacity(&self) -> usize {
        self.buf.len() - self.start
    }

    /// Make room for `additional` elements past the length, as [`Vec::reserve`].
    pub fn reserve(&mut self, additional: usize) {
        let need = self.len.saturating_add(additional);
        if need > self.capacity() {
            self.regrow(need);
        }
    }

    /// Move the elements into a new, aligned buffer with room for `capacity`.
    #[inline(never)]
    fn regrow(&mut self, capacity: usize) {
        let mut grown = Self::with_capacity(capacity);
        grown.buf[grown.start..grown.start + self.len].copy_from_slice(self);
        grown.len = self.len;
        *self = grown;
    }

    /// Remove every element, keeping the capacity.
    pub fn clear(&mut self) {
        self.len = 0;
    }

    /// Keep the first `n` elements, as [`Vec::truncate`].
    pub fn truncate(&mut self, n: usize) {
        self.len = self.len.min(n);
    }

    /// Resize to `n` elements, new ones `value`, as [`Vec::resize`].
    pub fn resize(&mut self, n: usize, value: T) {
        if n > self.capacity() {
            self.regrow(n);
        }
        let old = self.len;
        self.len = n;
        if n > old {
            self[old..].fill(value);
        }
    }

    /// Append `value`, doubling the capacity where it is full, as [`Vec::push`].
    #[inline]
    pub fn push(&mut self, value: T) {
        if self.len == self.capacity() {
            self.regrow((2 * self.len).max(4));
        }
        self.buf[self.start + self.len] = value;
        self.len += 1;
    }

    /// Append `values`, as [`Vec::extend_from_slice`].
    pub fn extend_from_slice(&mut self, values: &[T]) {
        self.reserve(values.len());
        let end = self.start + self.len;
        self.buf[end..end + values.len()].copy_from_slice(values);
        self.len += values.len();
    }

    /// Replace the contents by `values`, as `clear` and then `extend` of a `Vec` would.
    #[inline]
    pub fn fill_from(&mut self, values: impl IntoIterator<Item = T>) {
        self.clear();
        self.extend(values);
    }
}

/// The first index of `buf` at an [`ALIGN_BYTES`] boundary, if within the first `pad + 1`
/// elements; else 0.
fn aligned_start<T>(buf: &[T], pad: usize) -> usize {
    let offset = buf.as_ptr().align_offset(ALIGN_BYTES);
    if offset <= pad && offset <= buf.len() {
        offset
    } else {
        0
    }
}

/// Empty, without a buffer (nothing allocated, as `Vec::new`): what `std::mem::take` leaves.
impl<T: Copy + Default> Default for Column<T> {
    fn default() -> Self {
        Self {
            buf: Vec::new(),
            start: 0,
            len: 0,
        }
    }
}

/// The values the iterator promises (its size hint's lower bound) are written straight into
/// the room made for them, in a loop the compiler can vectorise; any more are pushed.
impl<T: Copy + Default> Extend<T> for Column<T> {
    #[inline]
    fn extend<I: IntoIterator<Item = T>>(&mut self, values: I) {
        let mut values = values.into_iter();
        let promised = values.size_hint().0;
        self.reserve(promised);
        let end = self.start + self.len;
        let mut written = 0;
        for (dst, v) in self.buf[end..end + promised].iter_mut().zip(&mut values) {
            *dst = v;
            written += 1;
        }
        self.len += written;
        for v in values {
            self.push(v);
        }
    }
}

impl<T: Copy + Default> Deref for Column<T> {
    type Target = [T];
    #[inline(always)]
    fn deref(&self) -> &[T] {
        &self.buf[self.start..self.start + self.len]
    }
}

impl<T: Copy + Default> DerefMut for Column<T> {
    #[inline(always)]
    fn deref_mut(&mut self) -> &mut [T] {
        &mut self.buf[self.start..self.start + self.len]
    }
}

impl<'a, T: Copy + Default> IntoIterator for &'a Column<T> {
    type Item = &'a T;
    type IntoIter = std::slice::Iter<'a, T>;
    fn into_iter(self) -> Self::IntoIter {
        self.iter()
    }
}

impl<'a, T: Copy + Default> IntoIterator for &'a mut Column<T> {
    type Item = &'a mut T;
    type IntoIter = std::slice::IterMut<'a, T>;
    fn into_iter(self) -> Self::IntoIter {
        self.iter_mut()
    }
}

/// A clone has the same elements and at least the same capacity, in a buffer of its own.
impl<T: Copy + Default> Clone for Column<T> {
    fn clone(&self) -> Self {
        let mut c = Self::with_capacity(self.capacity());
        c.extend_from_slice(self);
        c
    }
}

impl<T: Copy + Default + std::fmt::Debug> std::fmt::Debug for Column<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_list().entries(self.iter()).finish()
    }
}

impl<T: Copy + Default + PartialEq> PartialEq for Column<T> {
    fn eq(&self, other: &Self) -> bool {
        **self == **other
    }
}

impl<T: Copy + Default> FromIterator<T> for Column<T> {
    fn from_iter<I: IntoIterator<Item = T>>(values: I) -> Self {
        let mut c = Self::default();
        c.extend(values);
        c
    }
}

/// Serialised as the sequence of its values, the same as a `Vec<T>`.
impl<T: Copy + Default + Serialize> Serialize for Column<T> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        (**self).serialize(s)
    }
}

impl<'de, T: Copy + Default + Deserialize<'de>> Deserialize<'de> for Column<T> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        Vec::<T>::deserialize(d).map(|values| Self::from_slice(&values))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn aligned<T: Copy + Default>(c: &Column<T>) -> bool {
        (c.as_ptr() as usize).is_multiple_of(ALIGN_BYTES)
    }

    #[test]
    fn columns_start_on_a_line_through_growth_clones_and_fills() {
        for n in [0, 1, 7, 8, 9, 200, 20_000] {
            let mut c = Column::<f64>::zeros(n);
            assert!(aligned(&c), "zeros({n})");
            assert_eq!(c.len(), n);
            assert!(c.iter().all(|&v| v == 0.0));
            c.resize(n + 3, 2.5);
            assert!(aligned(&c) && c[n..] == [2.5; 3]);
            let d = c.clone();
            assert!(aligned(&d) && d == c && d.capacity() >= c.capacity());
            c.fill_from((0..n).map(|i| i as f64));
            assert!(aligned(&c));
            assert_eq!(&c[..], &(0..n).map(|i| i as f64).collect::<Vec<_>>()[..]);
            let mut u: Column<u32> = (0..n as u32).collect();
            assert!((n == 0 || aligned(&u)) && u.len() == n);
            for k in 0..100 {
                u.push(k);
            }
            assert!(aligned(&u) && u.len() == n + 100 && u[n + 99] == 99);
        }
    }

    #[test]
    fn the_vec_operations_keep_values_and_reuse_the_buffer() {
        let mut c = Column::from_slice(&[1.0, 2.0, 3.0, 4.0]);
        let p = c.as_ptr();
        c.resize(2, 0.0);
        assert_eq!(&c[..], &[1.0, 2.0]);
        // Growing back within the capacity sets the new elements, not the old values.
        c.resize(4, 9.0);
        assert_eq!(&c[..], &[1.0, 2.0, 9.0, 9.0]);
        c.fill_from([5.0, 6.0, 7.0]);
        assert_eq!(&c[..], &[5.0, 6.0, 7.0]);
        c.truncate(1);
        c.extend_from_slice(&[8.0]);
        assert_eq!(&c[..], &[5.0, 8.0]);
        assert_eq!(c.as_ptr(), p, "no new buffer within the capacity");
        c.fill_from((0..100).map(f64::from));
        assert_eq!(c.len(), 100);
        assert_eq!(c[99], 99.0);
        assert!(aligned(&c));
        let mut r = Column::<u32>::with_capacity(10);
        r.reserve(20);
        assert!(r.capacity() >= 20 && r.is_empty());
        let q = r.as_ptr();
        r.extend(0..20);
        r.clear();
        assert!(r.is_empty() && r.as_ptr() == q);
    }

    #[test]
    fn serialised_as_a_vec_of_its_values() {
        let values = vec![1.5, -2.0, 1e-300, f64::MAX];
        let c = Column::from_slice(&values);
        let config = bincode::config::standard();
        let encoded = bincode::serde::encode_to_vec(&c, config).expect("column");
        assert_eq!(
            encoded,
            bincode::serde::encode_to_vec(&values, config).expect("vec")
        );
        let (back, _): (Column, usize) =
            bincode::serde::decode_from_slice(&encoded, config).expect("decode");
        assert_eq!(back, c);
        assert!(aligned(&back));
    }
}
