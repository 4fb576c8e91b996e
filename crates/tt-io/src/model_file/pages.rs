//! The memory-mapped pages of a loaded basis, and dropping them from memory after use.

use memmap2::Mmap;

/// The memory-mapped pages of a loaded model's basis.
#[derive(Clone)]
pub struct BasisPages {
    pub(super) map: std::sync::Arc<memmap2::Mmap>,
    /// Offset of the basis in the map.
    pub(super) offset: usize,
    /// Bytes per texel (`per_texel` values).
    pub(super) texel_bytes: usize,
    pub(super) texels: usize,
}

impl std::fmt::Debug for BasisPages {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "BasisPages({} texels of {} bytes)", self.texels, self.texel_bytes)
    }
}

impl BasisPages {
    /// Drops the resident pages of texels `t0..t1` of the basis (clamped to the basis); they are read from the
    /// file again when next touched, so the values never change.
    pub fn release(&self, t0: usize, t1: usize) {
        let (t0, t1) = (t0.min(self.texels), t1.min(self.texels));
        if t0 < t1 {
            drop_pages(&self.map, self.offset + t0 * self.texel_bytes, (t1 - t0) * self.texel_bytes);
        }
    }
}

/// Drops the resident pages of `map[offset .. offset + len]` (they are read from the file again when touched).
#[allow(unsafe_code)] // MADV_DONTNEED on a read-only file mapping, see the SAFETY note
pub(super) fn drop_pages(map: &Mmap, offset: usize, len: usize) {
    #[cfg(unix)]
    {
        // SAFETY: the mapping is read-only and file-backed (not private-writable), so dropping its pages loses
        // nothing: a later access reads the same bytes from the file (or the page cache) again. The range lies
        // within the mapping (callers pass a sub-range of a tensor in it). Failure is harmless and ignored.
        let _ = unsafe { map.unchecked_advise_range(memmap2::UncheckedAdvice::DontNeed, offset, len) };
    }
    #[cfg(not(unix))]
    let _ = (map, offset, len);
}
