//! The model file's checksum (see [`super::spec`]): XXH64 over the metadata and the per-chunk hashes of the tensors.

use rayon::prelude::*;
use safetensors::Dtype;
use xxhash_rust::xxh64::xxh64;

use super::spec::{CHECKSUM_DOMAIN, CHUNK, KEY_CHECKSUM};

/// Per-chunk XXH64 hashes of a tensor's bytes, in parallel.
pub(super) fn chunk_hashes(bytes: &[u8]) -> Vec<u64> {
    bytes.par_chunks(CHUNK).map(|c| xxh64(c, 0)).collect()
}

/// What the checksum needs to know about one tensor.
pub(super) struct Digest {
    pub(super) name: String,
    pub(super) dtype: Dtype,
    pub(super) shape: Vec<usize>,
    pub(super) byte_len: usize,
    pub(super) chunks: Vec<u64>,
}

pub(super) fn dtype_name(d: Dtype) -> String {
    format!("{d:?}")
}

fn push_str(m: &mut Vec<u8>, s: &str) {
    m.extend_from_slice(&(s.len() as u64).to_le_bytes());
    m.extend_from_slice(s.as_bytes());
}

/// The checksum of the module docs, as 16 lowercase hex digits.
pub(super) fn checksum<'a>(meta: impl IntoIterator<Item = (&'a String, &'a String)>, digests: &mut [Digest]) -> String {
    let mut m = Vec::new();
    push_str(&mut m, CHECKSUM_DOMAIN);
    let mut kv: Vec<(&String, &String)> = meta.into_iter().filter(|(k, _)| k.as_str() != KEY_CHECKSUM).collect();
    kv.sort();
    for (k, v) in kv {
        push_str(&mut m, k);
        push_str(&mut m, v);
    }
    digests.sort_by(|a, b| a.name.cmp(&b.name));
    for d in digests.iter() {
        push_str(&mut m, &d.name);
        push_str(&mut m, &dtype_name(d.dtype));
        m.extend_from_slice(&(d.shape.len() as u64).to_le_bytes());
        for &s in &d.shape {
            m.extend_from_slice(&(s as u64).to_le_bytes());
        }
        m.extend_from_slice(&(d.byte_len as u64).to_le_bytes());
        for &c in &d.chunks {
            m.extend_from_slice(&c.to_le_bytes());
        }
    }
    format!("{:016x}", xxh64(&m, 0))
}

/// Non-finite count and first flat index of a basis stored as little-endian bytes, plus its chunk hashes: one
/// parallel pass over the data, in windows of [`WINDOW`] bytes; `release(offset, len)` is called after each
/// window is done with (a loader drops the window's pages of a memory-mapped basis, so that checking a basis
/// larger than the memory budget never holds it).
pub(super) fn scan_basis(bytes: &[u8], dtype: Dtype, release: &dyn Fn(usize, usize)) -> (Vec<u64>, usize, usize) {
    let width = if dtype == Dtype::F16 { 2 } else { 4 };
    let mut hashes = Vec::with_capacity(bytes.len().div_ceil(CHUNK));
    let mut count = 0;
    let mut first = None;
    for (wi, window) in bytes.chunks(WINDOW).enumerate() {
        let parts: Vec<(u64, usize, Option<usize>)> = window
            .par_chunks(CHUNK)
            .map(|c| {
                let (n, f) = nonfinite(c, width);
                (xxh64(c, 0), n, f)
            })
            .collect();
        for (ci, (h, c, f)) in parts.into_iter().enumerate() {
            hashes.push(h);
            count += c;
            first = first.or(f.map(|f| (wi * WINDOW + ci * CHUNK) / width + f));
        }
        release(wi * WINDOW, window.len());
    }
    (hashes, count, first.unwrap_or(0))
}

/// Bytes of a basis scanned at a time by [`scan_basis`]: 64 chunks, enough for every thread.
pub(super) const WINDOW: usize = 64 * CHUNK;

/// Non-finite count and first flat index of little-endian values (`dtype` F16 or F32), in parallel.
pub(super) fn scan_nonfinite(bytes: &[u8], dtype: Dtype) -> (usize, usize) {
    let width = if dtype == Dtype::F16 { 2 } else { 4 };
    let parts: Vec<(usize, Option<usize>)> = bytes.par_chunks(CHUNK).map(|c| nonfinite(c, width)).collect();
    let mut count = 0;
    let mut first = None;
    for (ci, (c, f)) in parts.into_iter().enumerate() {
        count += c;
        first = first.or(f.map(|f| ci * CHUNK / width + f));
    }
    (count, first.unwrap_or(0))
}

/// Non-finite count and first index within one piece of `width`-byte little-endian floats.
fn nonfinite(c: &[u8], width: usize) -> (usize, Option<usize>) {
    if width == 2 {
        count_nonfinite(c.chunks_exact(2).map(|b| u16::from_le_bytes([b[0], b[1]]) & 0x7c00 == 0x7c00))
    } else {
        count_nonfinite(
            c.chunks_exact(4).map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) & 0x7f80_0000 == 0x7f80_0000),
        )
    }
}

fn count_nonfinite(flags: impl Iterator<Item = bool>) -> (usize, Option<usize>) {
    let mut count = 0;
    let mut first = None;
    for (i, bad) in flags.enumerate() {
        if bad {
            count += 1;
            first = first.or(Some(i));
        }
    }
    (count, first)
}

#[cfg(test)]
mod tests {
    use super::super::save::{f16_bytes, f32_bytes};
    use super::*;
    use half::f16;

    #[test]
    fn xxh64_reference_vectors() {
        // Published XXH64 test vectors (seed 0).
        assert_eq!(xxh64(b"", 0), 0xEF46_DB37_51D8_E999);
        assert_eq!(xxh64(b"a", 0), 0xD24E_C4F1_A98C_6E5B);
        assert_eq!(xxh64(b"abc", 0), 0x44BC_2CF5_AD77_0999);
        assert_eq!(xxh64(b"Nobody inspects the spammish repetition", 0), 0xFBCE_A83C_8A37_8BF1);
    }
    #[test]
    fn nonfinite_scan_counts_and_locates() {
        let mut v = vec![1.0f32; 3 * CHUNK / 4 + 5];
        v[CHUNK / 4 + 2] = f32::NAN;
        v[3 * CHUNK / 4 + 1] = f32::NEG_INFINITY;
        let (h, count, first) = scan_basis(&f32_bytes(&v), Dtype::F32, &|_, _| {});
        assert_eq!(scan_nonfinite(&f32_bytes(&v), Dtype::F32), (count, first));
        assert_eq!((h.len(), count, first), (4, 2, CHUNK / 4 + 2));
        let hv: Vec<f16> = vec![f16::from_f32(0.5), f16::INFINITY, f16::NAN, f16::MAX];
        let (_, count, first) = scan_basis(&f16_bytes(&hv), Dtype::F16, &|_, _| {});
        assert_eq!((count, first), (2, 1));
    }
}
