//! Large zeroed f32 buffers for the basis.
//!
//! The basis is the one large allocation of a fit (up to gigabytes). An anonymous mapping advised for transparent
//! huge pages is filled with 512× fewer page faults than a `Vec`, which the basis loop otherwise spends a third of
//! its time on. Where huge pages are unavailable it is an ordinary mapping; where mapping fails, a `Vec`.
//!
//! Fresh memory is still the most variable part of a fit on a virtual machine. The development VM reports freed
//! 2 MB blocks back to its host (virtio-balloon free page reporting, `page_reporting_order` 9), a couple of seconds
//! after they are freed; a huge page on such a block must be backed again by the host when it is first written.
//! `perf_probe touch 320 PAUSE_MS` (fresh 320 MB mappings written by 2 threads, 16 Dec 2026) measured:
//!
//! | pause before each mapping | huge pages | 4 KiB pages |
//! |---|---|---|
//! | none (blocks freed just before are reused) | 0.028–0.52 s, mostly 0.03 | 0.070–0.086 s |
//! | 3 s (the freed blocks have been reported) | 0.38–0.45 s | 0.072–0.096 s |
//!
//! Huge pages are kept because they did not lose on whole fits (16 Dec 2026, through a temporary switch): repeated
//! fits of 196608 × 21 × 37 at 11 × 37 in one process took a median 0.32 s against 0.39 s (18 fits each), the
//! Bonn-size fit's basis stage 2.7–3.1 s against 3.6–3.8 s, and one-shot `tt fit` runs on a 256² paper-grid folder
//! showed no clear winner (basis stage 0.13–0.56 s against 0.20–0.27 s, four runs each). Without the host's free page reporting they are cheaper still (the 0.03 s row). The basis stage of
//! the 11 × 37 fit took 0.09–0.10 s in an experiment that reused an already-touched buffer, against 0.11–0.28 s
//! fresh. The buffer is not cached across fits: a one-fit process (`tt fit`) could not gain from it, and a library
//! should not hold hundreds of megabytes after its model is dropped.

use memmap2::MmapMut;

/// A zero-initialised, page-aligned `[f32]` of fixed length.
pub(crate) enum LargeF32 {
    /// An anonymous mapping (page-aligned, so f32-aligned).
    Mapped { map: MmapMut, len: usize },
    /// The fallback.
    Heap(Vec<f32>),
}

impl LargeF32 {
    /// `len` zeros.
    pub fn zeroed(len: usize) -> Self {
        let bytes = len.saturating_mul(4);
        if bytes >= 1 << 21 {
            if let Ok(map) = MmapMut::map_anon(bytes) {
                #[cfg(target_os = "linux")]
                let _ = map.advise(memmap2::Advice::HugePage);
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
        for len in [0usize, 10, 3 << 20] {
            let mut b = LargeF32::zeroed(len);
            assert!(b.as_ref().iter().all(|&x| x == 0.0));
            if len > 0 {
                b.as_mut_slice()[len - 1] = 2.5;
                assert_eq!(b.as_ref()[len - 1], 2.5);
            }
            assert_eq!(b.as_ref().len(), len);
        }
    }
}
