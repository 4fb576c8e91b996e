//! Tuning knobs for benchmarks and probes, passed explicitly (the library reads no environment variables).

/// Internal tuning of the streaming loops and the basis buffer, for benchmarks and probes that compare code paths.
/// [`Tuning::default`] is what every public entry point uses; the `*_tuned` functions take one explicitly.
#[doc(hidden)]
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Tuning {
    /// Texels per chunk of a Gram pass with no projection, instead of the size derived from the scratch budget.
    pub gram_chunk: Option<usize>,
    /// Texels per fused Gram piece (at least 16), instead of the size derived from the cache budget.
    pub gram_piece: Option<usize>,
    /// Whether the projected Grams of HOOI pack the data tensor's chunk one unfolding part at a time as the first
    /// mode product reads it (else the whole chunk is copied before the products).
    pub hooi_pack_parts: bool,
    /// Texels per chunk of a projected Gram (at least 16), instead of the size derived from the scratch budget.
    pub hooi_chunk: Option<usize>,
    /// Whether a HOOI step whose one projection keeps more than half of its mode takes the Gram of the complement
    /// (`G_n − Gram of the discarded part`, see [`crate::hooi`]) rather than of the projection itself.
    pub hooi_complement: bool,
    /// Whether the basis's last product runs fused with its transpose (where the CPU has the kernels).
    pub basis_fused: bool,
    /// Whether the basis buffer asks for transparent huge pages (else 4 KiB pages).
    pub basis_huge_pages: bool,
    /// Whether the basis buffer is backed up front (`MADV_POPULATE_WRITE`) rather than faulted in as written.
    pub basis_populate: bool,
}

impl Default for Tuning {
    fn default() -> Self {
        Self {
            gram_chunk: None,
            gram_piece: None,
            hooi_pack_parts: true,
            hooi_chunk: None,
            hooi_complement: true,
            basis_fused: true,
            basis_huge_pages: true,
            basis_populate: true,
        }
    }
}
