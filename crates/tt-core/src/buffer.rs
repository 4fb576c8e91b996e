//! Large zeroed f32 buffers for the basis.
//!
//! The basis is the one large allocation of a fit (up to gigabytes). It is an anonymous mapping of ordinary 4 KiB
//! pages (advised `MADV_NOHUGEPAGE`, so also where transparent huge pages are on for every mapping), all backed up
//! front (`MADV_POPULATE_WRITE`, Linux 5.14+, each rayon thread populating one part) before the basis loop writes
//! it. Where populating is unsupported, the pages fault in as they are written; where mapping fails, the buffer is
//! a `Vec`.
//!
//! Why populate: faulting the pages in from inside the basis loop interrupts its kernels, and each fault zeroes its
//! page through the caches the loop is working in. With huge pages in both arms (16 Dec 2026, alternating in one
//! session through the internal switch `TT_BASIS_NO_POPULATE`), populating gave a median basis stage of 0.144 s
//! against 0.194 s (`perf_probe fitrep`, 196608 × 21 × 37 at 11 × 37, 18 fits each), and `perf_probe fitratio`
//! medians of 1.43×, 1.45×, 1.56× and 1.54× against 1.50×, 1.72×, 1.92× and 1.65×. Without populating, 4 KiB
//! pages were slower still: repeated fits took a median 0.39 s against 0.32 s with huge pages (18 fits each).
//!
//! Why not transparent huge pages: on a virtual machine they have a slow case. The development VM reports freed 2 MB
//! blocks back to its host (virtio-balloon free page reporting, `page_reporting_order` 9) a few seconds after they
//! are freed, and a huge page on such a block must be backed again by the host when it is first written.
//! `perf_probe touch 320 PAUSE_MS` (fresh 320 MB mappings advised for huge or 4 KiB pages and backed by 2 threads,
//! medians of 6, 16 Dec 2026, 06:20):
//!
//! | pause before each mapping | huge, written | 4 KiB, written | huge, populated | 4 KiB, populated |
//! |---|---|---|---|---|
//! | none (blocks freed just before are reused) | 0.028 s (0.027–0.45) | 0.074 s | 0.028 s (0.025–0.038) | 0.057 s |
//! | 3 s (the freed blocks have been reported) | 0.451 s | 0.097 s | 0.443 s | 0.078 s (0.047–0.103) |
//!
//! Populated 4 KiB pages cost about 0.03 s more than huge pages in the good case and 0.37 s less in the bad one,
//! which whole fits hit often. Populated both ways, alternating in one session (through a temporary switch), the
//! interleaved probe's medians slightly favoured huge pages and the other measurements favoured 4 KiB pages:
//!
//! - `perf_probe fitratio`, four runs each: medians 1.73×, 1.52×, 1.60× and 1.52× with 4 KiB pages, against
//!   1.40×, 1.54×, 1.58× and 1.51× with huge pages, and 5 of 40 pairs above 2.5× with either;
//! - `cargo bench --bench core -- "paper_21x37|paper_11x37"`: `fit/paper_11x37` 245.6, 255.3 and 253.3 ms against
//!   257.9, 261.9 and 258.7 ms;
//! - the Bonn-size fit (`perf_probe fit 196608 81 81 27 61`): basis stage 3.06 and 2.99 s against 3.45 and 3.41 s;
//! - one-shot `tt fit` on a 256² folder of the paper's 777 directions: basis stage 0.129–0.147 s against
//!   0.120–0.413 s (four runs each).
//!
//! Fresh memory can be slow to back with either page size. In a new process, whose first allocations come from
//! memory the VM reported to its host long before, populating the 4 KiB basis took 0.45 s and 0.43 s in the first
//! two fits, 0.19 s in the third, and 0.046–0.053 s from then on (`TT_REPS=8 perf_probe fitrep`, timing the
//! populate call, 16 Dec 2026). The benches warm up for this; a one-fit process such as `tt fit` pays it when the
//! host has taken the memory back.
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
                // 4 KiB pages even where transparent huge pages are on for every mapping (see the module docs).
                #[cfg(target_os = "linux")]
                let _ = map.advise(memmap2::Advice::NoHugePage);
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
