//! Large zeroed f32 buffers for the basis, the one large allocation of a fit.
//!
//! The buffer is an anonymous mapping rounded up to whole 2 MB huge pages and advised `MADV_HUGEPAGE` (one page
//! fault then zeroes 2 MB instead of 4 KiB), and all of it is backed up front (`MADV_POPULATE_WRITE`, Linux 5.14+,
//! each rayon thread populating one part), so that page faults do not interrupt the basis kernels or zero pages
//! through the caches they work in. Where huge pages are off, it is made of 4 KiB pages; where populating is
//! unsupported, the pages fault in as they are written; where mapping fails, the buffer is a `Vec`. It is not
//! cached across fits: a library should not hold hundreds of megabytes after its model is dropped.

use memmap2::MmapMut;

/// A zero-initialised, page-aligned `[f32]` of fixed length.
pub(crate) enum LargeF32 {
    /// An anonymous mapping (page-aligned, so f32-aligned).
    Mapped { map: MmapMut, len: usize },
    /// The fallback.
    Heap(Vec<f32>),
}

impl LargeF32 {
    /// `len` zeros; `huge_pages` asks for transparent huge pages (else 4 KiB pages), `populate` backs the mapping
    /// up front (see [`crate::tuning::Tuning`]).
    pub fn zeroed_tuned(len: usize, huge_pages: bool, populate: bool) -> Self {
        let bytes = len.saturating_mul(4);
        if bytes >= HUGE {
            // Whole huge pages, so that the kernel aligns the mapping to them (the tail past `len` is never touched).
            if let Some(map) = bytes.checked_next_multiple_of(HUGE).and_then(|m| MmapMut::map_anon(m).ok()) {
                #[cfg(target_os = "linux")]
                {
                    let advice = if huge_pages { memmap2::Advice::HugePage } else { memmap2::Advice::NoHugePage };
                    let _ = map.advise(advice);
                    if populate {
                        populate_map(&map, bytes);
                    }
                }
                #[cfg(not(target_os = "linux"))]
                let _ = (huge_pages, populate);
                return LargeF32::Mapped { map, len };
            }
        }
        LargeF32::Heap(vec![0.0; len])
    }

    /// The values, mutable.
    pub fn as_mut_slice(&mut self) -> &mut [f32] {
        match self {
            // SAFETY: the mapping holds `len * 4` bytes, is page-aligned (so aligned for f32), zero-initialised by
            // the kernel (a valid f32 bit pattern), and borrowed mutably through `self`.
            LargeF32::Mapped { map, len } => unsafe {
                std::slice::from_raw_parts_mut(map.as_mut_ptr().cast::<f32>(), *len)
            },
            LargeF32::Heap(v) => v,
        }
    }
}

/// Asks for transparent huge pages over the whole 2 MB pages inside `v` (Linux, buffers of at least 4 MB; a no-op
/// elsewhere or when refused). A fresh zeroed `Vec` that large is an untouched anonymous mapping, so its first
/// writes then fault in and zero 2 MB at a time instead of 4 KiB: the data tensor of a folder is written once,
/// image by image, by the decoding threads.
pub(crate) fn advise_huge_pages(v: &mut [f32]) {
    #[cfg(target_os = "linux")]
    {
        let start = v.as_mut_ptr() as usize;
        let end = start + std::mem::size_of_val(v);
        let (a, b) = (start.next_multiple_of(HUGE), end / HUGE * HUGE);
        if end - start >= 2 * HUGE && b > a {
            // SAFETY: `a .. b` lies inside `v`'s allocation, borrowed mutably here; MADV_HUGEPAGE changes how its
            // pages are backed, never their contents.
            let _ =
                unsafe { rustix::mm::madvise(a as *mut std::ffi::c_void, b - a, rustix::mm::Advice::LinuxHugepage) };
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = v;
}

/// One transparent huge page (x86-64, and aarch64 with 4 KiB base pages).
const HUGE: usize = 1 << 21;

/// Backs the first `bytes` of `map` now, the current rayon pool's threads each populating a part (a multiple of
/// 2 MB). An error (a kernel older than 5.14, or memory pressure) only leaves the remaining pages to fault in when
/// written.
#[cfg(target_os = "linux")]
fn populate_map(map: &MmapMut, bytes: usize) {
    let threads = rayon::current_num_threads().max(1);
    let part = bytes.div_ceil(threads).div_ceil(HUGE) * HUGE;
    rayon::scope(|s| {
        for off in (0..bytes).step_by(part.max(1)) {
            s.spawn(move |_| {
                let _ = map.advise_range(memmap2::Advice::PopulateWrite, off, part.min(bytes - off));
            });
        }
    });
}

impl AsRef<[f32]> for LargeF32 {
    fn as_ref(&self) -> &[f32] {
        match self {
            // SAFETY: as in `as_mut_slice`, for a shared borrow.
            LargeF32::Mapped { map, len } => unsafe { std::slice::from_raw_parts(map.as_ptr().cast::<f32>(), *len) },
            LargeF32::Heap(v) => v,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zeroed_buffers_are_writable_and_readable() {
        for (len, huge, populate) in
            [(0usize, true, true), (10, true, true), (3 << 20, true, true), (3 << 20, false, false)]
        {
            let mut b = LargeF32::zeroed_tuned(len, huge, populate);
            assert!(b.as_ref().iter().all(|&x| x == 0.0));
            if len > 0 {
                b.as_mut_slice()[len - 1] = 2.5;
                assert_eq!(b.as_ref()[len - 1], 2.5);
            }
            assert_eq!(b.as_ref().len(), len);
        }
    }
}
