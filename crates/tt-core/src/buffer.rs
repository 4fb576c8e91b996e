//! Large zeroed f32 buffers for the basis.
//!
//! The basis is the one large allocation of a fit (up to gigabytes). An anonymous mapping advised for transparent
//! huge pages is filled with 512× fewer page faults than a `Vec`, which the basis loop otherwise spends a third of
//! its time on. Where huge pages are unavailable it is an ordinary mapping; where mapping fails, a `Vec`.
//!
//! The mapping is then backed in one go (`MADV_POPULATE_WRITE`, Linux 5.14+), each rayon thread populating one
//! part, before the basis loop writes it. Faulting the pages in from inside that loop instead interrupts its kernels
//! every 2 MB: each fault zeroes a huge page through the caches the loop is working in. Alternating the two in one
//! session (16 Dec 2026, through the internal switch `TT_BASIS_NO_POPULATE`):
//!
//! - `perf_probe fitrep` (196608 × 21 × 37 at 11 × 37, 18 fits each): median basis stage 0.144 s against 0.194 s;
//! - `perf_probe fitratio`: fit / (GEMM flops ÷ in-run Gram rate), medians 1.43×, 1.45×, 1.56× and 1.54× against
//!   1.50×, 1.72×, 1.92× and 1.65×;
//! - `cargo bench --bench core -- "paper_21x37|paper_11x37"`: the same ratio 1.20× and 1.31× against 1.62× and
//!   1.52×;
//! - the Bonn-size fit (`perf_probe fit 196608 81 81 27 61`) and one-shot `tt fit` runs: no difference beyond the
//!   noise.
//!
//! Fresh memory is still the most variable part of a fit on a virtual machine. The development VM reports freed
//! 2 MB blocks back to its host (virtio-balloon free page reporting, `page_reporting_order` 9) a few seconds after
//! they are freed, and a huge page on such a block must be backed again by the host when it is first written.
//! `perf_probe touch 320 PAUSE_MS` (fresh 320 MB mappings written by 2 threads) measured:
//!
//! | pause before each mapping | huge pages | 4 KiB pages |
//! |---|---|---|
//! | none (blocks freed just before are reused) | 0.027–0.52 s, mostly 0.03 | 0.068–0.086 s |
//! | 3 s (the freed blocks have been reported) | 0.38–0.45 s | 0.072–0.096 s |
//!
//! Huge pages are kept because they did not lose on whole fits (the same day, through a temporary switch). Without
//! populating, repeated fits of 196608 × 21 × 37 at 11 × 37 in one process took a median 0.32 s against 0.39 s with
//! 4 KiB pages (18 fits each), the Bonn-size fit's basis stage 2.7–3.1 s against 3.6–3.8 s, and one-shot `tt fit`
//! runs on a 256² folder of the paper's 777 directions showed no clear winner (basis stage 0.13–0.56 s against
//! 0.20–0.27 s, four runs each). With populating, `perf_probe fitratio` gave medians of 1.40× and 1.54× against
//! 1.73× and 1.52× with 4 KiB pages, whose fits had the same slow outliers (up to 3.9×).
//!
//! The buffer is not cached across fits: a one-fit process (`tt fit`) could not gain from it, and a library should
//! not hold hundreds of megabytes after its model is dropped.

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
                // `TT_BASIS_NO_POPULATE` leaves the pages to fault in (an internal knob for A/B probes, not an
                // interface).
                #[cfg(target_os = "linux")]
                if std::env::var_os("TT_BASIS_NO_POPULATE").is_none() {
                    populate(&map);
                }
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

/// Backs every page of `map` now, the current rayon pool's threads each populating a part (a multiple of 2 MB). An
/// error (a kernel older than 5.14, or memory pressure) only leaves the remaining pages to fault in when written.
#[cfg(target_os = "linux")]
fn populate(map: &MmapMut) {
    let bytes = map.len();
    let threads = rayon::current_num_threads().max(1);
    let part = bytes.div_ceil(threads).div_ceil(1 << 21) << 21;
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
