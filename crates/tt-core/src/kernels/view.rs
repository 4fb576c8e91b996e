//! The block view the kernels read and the 64-byte-aligned buffers they stage into; [`crate::block`] builds on them.

/// A read-only block: element `(f, c)` at `data[f * row_stride + c]`, `f` row-major over `dims`.
#[derive(Clone, Copy)]
pub(crate) struct BlockRef<'a> {
    pub data: &'a [f32],
    pub dims: &'a [usize],
    pub cols: usize,
    pub row_stride: usize,
}

/// `len` floats of `buf` starting on a 64-byte cache line, reusing its allocation; their values are whatever the
/// buffer held (callers overwrite what they read, and re-zeroing a part on every call cost more than the copy).
/// The allocator aligns a `Vec<f32>` to 16 bytes only, and a 64-byte vector load from a misaligned row splits across
/// two lines on every load.
pub(crate) fn aligned(buf: &mut Vec<f32>, len: usize) -> &mut [f32] {
    let skip = aligned_start(buf, len);
    &mut buf[skip..skip + len]
}

/// Grows `buf` (if needed) to hold `len` floats from a 64-byte boundary, and returns that boundary's index.
pub(crate) fn aligned_start(buf: &mut Vec<f32>, len: usize) -> usize {
    if buf.len() < len + 15 {
        buf.resize(len + 15, 0.0);
    }
    (buf.as_ptr() as usize).wrapping_neg() % 64 / 4
}
