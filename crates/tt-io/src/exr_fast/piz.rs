//! PIZ decompression of one block: OpenEXR's wavelet + Huffman codec (Christian Rouet's PIZ), following
//! OpenEXR's `ImfPizCompressor.cpp` (bitmap, reverse look-up table, per-channel wavelet), `ImfHuf.cpp` (packed code
//! lengths, canonical codes, a 14-bit decoding table with a list for longer codes, zero runs) and `ImfWav.cpp`
//! (the 2D Haar-like wavelet in its 14- and 16-bit forms). The tables are kept in a [`Piz`] and reused block after
//! block, so a block costs its own data, not a fresh 65 537-entry code table.

/// Why a PIZ block is corrupt.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct PizError(pub &'static str);

pub(crate) type Result<T> = std::result::Result<T, PizError>;

const U16_RANGE: usize = 1 << 16;
const BITMAP_SIZE: usize = U16_RANGE >> 3;

/// Literal bits (`HUF_ENCBITS`) and the symbols, one more than the 16-bit values: the run-length code.
const ENC_SIZE: usize = (1 << 16) + 1;
/// Bits resolved by the first-level look-up, OpenEXR's 14: codes up to this long are one table read; longer ones
/// are found by comparing the bit window with each length's first canonical code (OpenEXR 3's `FastHufDecoder`
/// idea), so the table needs no second level. Half-float images' codes are rarely longer.
const DEC_BITS: u32 = 14;
const DEC_SIZE: usize = 1 << DEC_BITS;
/// Longest code length the 6-bit table can state.
const MAX_LEN: usize = 58;
/// Longest code we decode: the bit window holds 56 bits after a refill. A Huffman code this long needs symbol
/// frequencies growing like Fibonacci numbers up to F(57) ≈ 3.6·10^11, far beyond any block's values.
const MAX_DECODED_LEN: usize = 56;
const SHORT_ZEROCODE_RUN: u64 = 59;
const LONG_ZEROCODE_RUN: u64 = 63;
const SHORTEST_LONG_RUN: u64 = 2 + LONG_ZEROCODE_RUN - SHORT_ZEROCODE_RUN;

/// A first-level entry holds `symbol << SYM_SHIFT | flag | len` (symbols need 17 bits, lengths 1..=14 in the low
/// 6 bits, which a shift of the window uses as its count). [`SPECIAL`] marks the run-length symbol's entries and,
/// with a length of 0, the slots of longer codes (or of none), so that one test finds every entry that is not a
/// literal value.
const SYM_SHIFT: u32 = 8;
const LEN_MASK: u32 = 0x3f;
const SPECIAL: u32 = 0x80;

const NOT_ENOUGH_DATA: PizError = PizError("decoded data are shorter than expected");
const TOO_MUCH_DATA: PizError = PizError("decoded data are longer than expected");
const INVALID_CODE: PizError = PizError("invalid Huffman code");
const INVALID_TABLE_ENTRY: PizError = PizError("invalid Huffman code table entry");
const TABLE_TOO_LONG: PizError = PizError("Huffman code table is longer than expected");
const END_OF_TABLE: PizError = PizError("unexpected end of Huffman code table data");

/// [`Piz::codes`] entries are `symbol << CODE_SHIFT | length`.
const CODE_SHIFT: u32 = 6;
const LEN_BITS: u32 = (1 << CODE_SHIFT) - 1;

/// The reusable state of the decoder (about 750 kB once grown; each thread keeps two).
pub(crate) struct Piz {
    /// The symbols of the block's `[im, iM]` with a code, ascending, as `symbol << CODE_SHIFT | length`: OpenEXR's
    /// 65 537-entry table without its zeros, so that a block's table costs the symbols it uses. The first
    /// `n_codes` are the block's; the buffer is kept at [`ENC_SIZE`] entries, one per possible symbol.
    codes: Vec<u32>,
    n_codes: usize,
    /// First-level look-up by the next [`DEC_BITS`] bits (entries as at [`SYM_SHIFT`]): a code up to
    /// [`DEC_BITS`] long fills the slots it prefixes; the others are [`SPECIAL`] with length 0.
    dec: Box<[u32; DEC_SIZE]>,
    /// Each `dec` entry's low byte (length and flag): the pair loop's chain from one code to the next reads this
    /// 16 kB table, which stays in L1, and the symbol from `dec` beside it.
    dec_len: Box<[u8; DEC_SIZE]>,
    /// The canonical code: `first[l]` is the first (numerically lowest) code of length `l`, `count[l]` how many
    /// there are, their symbols ascending at `by_length[start[l]..]`.
    first: [u64; MAX_LEN + 1],
    count: [u32; MAX_LEN + 1],
    start: [u32; MAX_LEN + 1],
    by_length: Vec<u32>,
    /// The block's run-length symbol, iM.
    rlc: u32,
    /// The longest code length present.
    max_len: usize,
    /// Reverse look-up: wavelet-domain value → 16-bit sample (`reverseLutFromBitmap`).
    /// Entries past the block's values are 0, as in OpenEXR; `lut_len` is how many were set.
    lut: Box<[u16; U16_RANGE]>,
    lut_len: usize,
    /// The same table as HALF values converted to `f32` (filled by [`Piz::decompress`] when a channel is HALF),
    /// and whether its set entries are all finite.
    lut_f32: Box<[f32; U16_RANGE]>,
    lut_f32_len: usize,
    lut_f32_finite: bool,
    /// The decoded block in the wavelet's value domain (before `lut`), channel after channel, each channel's
    /// lines one after another.
    out: Vec<u16>,
}

/// A decompressed block: 16-bit words still to be mapped through `lut` (or `lut_f32` for HALF samples).
pub(crate) struct Planes<'a> {
    pub(crate) words: &'a [u16],
    pub(crate) lut: &'a [u16; U16_RANGE],
    pub(crate) lut_f32: &'a [f32; U16_RANGE],
    /// Whether every value `lut_f32` maps to is finite (no per-value check needed).
    pub(crate) all_finite: bool,
}

impl Piz {
    pub(crate) fn new() -> Self {
        Self {
            codes: Vec::new(),
            n_codes: 0,
            dec: Box::new([0; DEC_SIZE]),
            dec_len: Box::new([0; DEC_SIZE]),
            first: [0; MAX_LEN + 1],
            count: [0; MAX_LEN + 1],
            start: [0; MAX_LEN + 1],
            by_length: Vec::new(),
            rlc: 0,
            max_len: 0,
            lut: Box::new([0; U16_RANGE]),
            lut_len: 0,
            lut_f32: vec![0.0; U16_RANGE].into_boxed_slice().try_into().unwrap_or_else(|_| unreachable!()),
            lut_f32_len: 0,
            lut_f32_finite: true,
            out: Vec::new(),
        }
    }

    /// Decompresses one PIZ `block` of `nx × ny` pixels whose channels hold `sizes[c]` 16-bit words per sample
    /// (1 for HALF, 2 for FLOAT and UINT). Returns the samples planar: channel `c` starts at the sum of the earlier
    /// channels' `nx·ny·sizes`, its lines one after another, 32-bit samples as (low, high) little-endian words,
    /// each word still to be mapped through the returned reverse look-up table (so that the caller maps and
    /// converts in one pass).
    pub(crate) fn decompress(&mut self, block: &Block<'_>) -> Result<Planes<'_>> {
        let coded = self.prepare(block)?;
        self.decode_prepared(block, &coded)
    }

    /// Two blocks at once, their Huffman decodes interleaved in one loop: each code's look-up waits on the
    /// previous code's length, so a single stream leaves the core mostly idle, and a second, independent stream
    /// fills it. The same results as a [`Piz::decompress`] of each.
    pub(crate) fn decompress_pair<'p>(
        a: &'p mut Piz,
        b: &'p mut Piz,
        block_a: &Block<'_>,
        block_b: &Block<'_>,
    ) -> (Result<Planes<'p>>, Result<Planes<'p>>) {
        match (a.prepare(block_a), b.prepare(block_b)) {
            (Ok(ca), Ok(cb)) => {
                let (mut oa, mut ob) = (a.take_out(ca.total), b.take_out(cb.total));
                let (ra, rb) = decode_pair((a, &ca, &mut oa), (b, &cb, &mut ob));
                a.out = oa;
                b.out = ob;
                (ra.map(move |()| a.finish(block_a, ca.max_value)), rb.map(move |()| b.finish(block_b, cb.max_value)))
            }
            (ca, cb) => (
                ca.and_then(move |c| a.decode_prepared(block_a, &c)),
                cb.and_then(move |c| b.decode_prepared(block_b, &c)),
            ),
        }
    }

    /// The Huffman decode, wavelet and HALF table of a [`Piz::prepare`]d block.
    fn decode_prepared(&mut self, block: &Block<'_>, coded: &Coded<'_>) -> Result<Planes<'_>> {
        let mut out = self.take_out(coded.total);
        let decoded = Stream::new(coded).finish(self, &mut out);
        self.out = out;
        decoded?;
        Ok(self.finish(block, coded.max_value))
    }

    /// The output buffer, `total` zeros (returned to `self.out` after decoding).
    fn take_out(&mut self, total: usize) -> Vec<u16> {
        let mut out = std::mem::take(&mut self.out);
        out.clear();
        out.resize(total, 0);
        out
    }

    /// A block's bitmap, reverse look-up table, Huffman header and code tables: everything before its bits.
    fn prepare<'d>(&mut self, block: &Block<'d>) -> Result<Coded<'d>> {
        let words_per_pixel: usize = block.sizes.iter().sum();
        let total = block.nx.checked_mul(block.ny).and_then(|n| n.checked_mul(words_per_pixel)).ok_or(TOO_MUCH_DATA)?;
        let (min_nz, rest) = read_u16(block.data)?;
        let (max_nz, rest) = read_u16(rest)?;
        let (min_nz, max_nz) = (usize::from(min_nz), usize::from(max_nz));
        if min_nz >= BITMAP_SIZE || max_nz >= BITMAP_SIZE {
            return Err(PizError("PIZ bitmap range out of bounds"));
        }
        let (bits, rest) = if min_nz <= max_nz { split(rest, max_nz - min_nz + 1)? } else { (&[][..], rest) };
        let max_value = self.reverse_lut(min_nz, bits);
        let (len, rest) = split(rest, 4)?;
        let len = i32::from_le_bytes([len[0], len[1], len[2], len[3]]);
        let len = usize::try_from(len).map_err(|_| PizError("negative PIZ data length"))?;
        let huff = rest.get(..len).ok_or(PizError("PIZ data length exceeds the block"))?;
        let (input, nbits, rlc) = self.huf_tables(huff, total)?;
        Ok(Coded { input, nbits, rlc, total, max_value })
    }

    /// The inverse wavelet of each decoded plane, and the HALF table if a channel is HALF.
    fn finish(&mut self, block: &Block<'_>, max_value: u16) -> Planes<'_> {
        let (nx, ny) = (block.nx, block.ny);
        // ImfPizCompressor.cpp: each channel (and each 16-bit half of a 32-bit channel) is a wavelet-coded plane.
        let mut start = 0;
        for &size in block.sizes {
            let n = nx * ny * size;
            if let Some(plane) = self.out.get_mut(start..start + n) {
                for j in 0..size {
                    if let Some(p) = plane.get_mut(j..) {
                        wav2_decode(p, nx, size, ny, nx * size, max_value);
                    }
                }
            }
            start += n;
        }
        if block.sizes.contains(&1) {
            self.half_lut();
        }
        Planes { words: &self.out, lut: &self.lut, lut_f32: &self.lut_f32, all_finite: self.lut_f32_finite }
    }

    /// Fills `lut_f32` from `lut` (HALF bits to `f32`), zeros past the block's values as in `lut`.
    fn half_lut(&mut self) {
        use half::slice::{HalfBitsSliceExt, HalfFloatSliceExt};
        let k = self.lut_len;
        let (set, rest) = self.lut_f32.split_at_mut(k);
        self.lut[..k].reinterpret_cast::<half::f16>().convert_to_f32_slice(set);
        if let Some(stale) = rest.get_mut(..self.lut_f32_len.saturating_sub(k)) {
            stale.fill(0.0);
        }
        self.lut_f32_len = k;
        // A HALF value is infinite or NaN when its exponent bits are all set; folded without an early exit, so
        // that the test is vectorized.
        self.lut_f32_finite = !self.lut[..k].iter().fold(false, |any, &h| any | (h & 0x7c00 == 0x7c00));
    }

    /// `reverseLutFromBitmap`: the sorted values present (0 always), returning the largest wavelet-domain value.
    fn reverse_lut(&mut self, min_nz: usize, bits: &[u8]) -> u16 {
        let mut k = 1;
        self.lut[0] = 0;
        // Eight bitmap bytes at a time: bit j of the little-endian word is value 8·(its first byte) + j.
        for (i, chunk) in bits.chunks(8).enumerate() {
            let mut b8 = [0u8; 8];
            b8[..chunk.len()].copy_from_slice(chunk);
            let base = 8 * (min_nz + 8 * i);
            let mut word = u64::from_le_bytes(b8);
            if base == 0 {
                word &= !1;
            }
            while word != 0 {
                // At most 2^16 - 1 values besides 0: k stays below U16_RANGE.
                if let Some(slot) = self.lut.get_mut(k) {
                    *slot = (base + word.trailing_zeros() as usize) as u16;
                }
                k += 1;
                word &= word - 1;
            }
        }
        if let Some(stale) = self.lut.get_mut(k..self.lut_len) {
            stale.fill(0);
        }
        self.lut_len = k;
        (k - 1) as u16
    }

    /// `hufUncompress` up to its decoding: the 20-byte header (im, iM, table length, bit count, 0), the packed
    /// code lengths, the tables. Returns the coded bits, their number and the run-length symbol.
    fn huf_tables<'d>(&mut self, data: &'d [u8], total: usize) -> Result<(&'d [u8], u64, u32)> {
        if data.len() < 20 {
            return Err(if total == 0 { PizError("missing Huffman header") } else { NOT_ENOUGH_DATA });
        }
        let word = |i: usize| u32::from_le_bytes([data[i], data[i + 1], data[i + 2], data[i + 3]]) as usize;
        let (im, i_max, nbits) = (word(0), word(4), word(12));
        if im >= ENC_SIZE || i_max >= ENC_SIZE {
            return Err(END_OF_TABLE);
        }
        let rest = &data[20..];
        let nbytes = nbits.div_ceil(8);
        if nbytes > rest.len() {
            return Err(NOT_ENOUGH_DATA);
        }
        let used = self.unpack_enc_table(rest, im, i_max)?;
        let rest = &rest[used..];
        if nbits > 8 * rest.len() {
            return Err(PizError("invalid number of bits"));
        }
        self.rlc = i_max as u32;
        self.build_tables()?;
        Ok((&rest[..nbytes], nbits as u64, i_max as u32))
    }

    /// `hufUnpackEncTable`: 6-bit code lengths, 59..=62 a short run of zero lengths, 63 + 8 bits a long one.
    /// Keeps the symbols with a non-zero length in [`Piz::codes`]; returns the bytes consumed. Branch-free per
    /// entry: lengths and runs alternate unpredictably.
    fn unpack_enc_table(&mut self, data: &[u8], im: usize, i_max: usize) -> Result<usize> {
        if self.codes.len() < ENC_SIZE {
            self.codes.resize(ENC_SIZE, 0);
        }
        let mut n = 0usize;
        let mut s = Bits { input: data, pos: 0, window: 0, bits: 0 };
        let limit = 8 * data.len() as u64;
        let mut i = im;
        while i <= i_max {
            // A length and a run byte at most: 14 bits.
            if s.bits < 14 {
                s.refill();
            }
            let w = s.window;
            let l = (w >> 58) as usize;
            let long = l == LONG_ZEROCODE_RUN as usize;
            let zeros = if long {
                ((w >> 50) & 0xff) as usize + SHORTEST_LONG_RUN as usize
            } else if l >= SHORT_ZEROCODE_RUN as usize {
                l + 2 - 59
            } else {
                1
            };
            // Six bits, or fourteen for a long run: both shifts are ready when the choice is.
            (s.window, s.bits) = if long { (w << 14, s.bits - 14) } else { (w << 6, s.bits - 6) };
            // Written always, kept (n counts it) for a length 1..=58; i < ENC_SIZE.
            if let Some(slot) = self.codes.get_mut(n) {
                *slot = (i as u32) << CODE_SHIFT | l as u32;
            }
            n += usize::from(l.wrapping_sub(1) < MAX_LEN);
            if zeros > 1 && i + zeros > i_max + 1 {
                // Past the data every entry reads as a zero length, so an overrun shows here or below.
                return Err(if s.used() > limit { END_OF_TABLE } else { TABLE_TOO_LONG });
            }
            i += zeros;
        }
        if s.used() > limit {
            return Err(END_OF_TABLE);
        }
        self.n_codes = n;
        // The bytes the lengths occupy (OpenEXR reads them a byte at a time, as needed).
        Ok(s.used().div_ceil(8) as usize)
    }

    /// `hufCanonicalCodeTable` and `hufBuildDecTable`: shorter codes are numerically higher, equal lengths count
    /// up with the symbol. Codes up to [`DEC_BITS`] long fill the first-level slots they prefix; longer ones are
    /// kept per length. A table whose codes are not prefix-free (OpenEXR finds most such tables when slots
    /// collide) is refused, so that every accepted stream has one decoding.
    fn build_tables(&mut self) -> Result<()> {
        // The codes of each length, in two tallies: the list's front and back halves, counted in turn (so that
        // equal lengths in a row are two chains of `+= 1`, not one); the back half is numbered after the front.
        let codes = self.codes.get(..self.n_codes).unwrap_or_default();
        let (front, back) = codes.split_at(codes.len() / 2);
        let mut tally = [[0u32; 64]; 2];
        for (i, &b) in back.iter().enumerate() {
            if let Some(&f) = front.get(i) {
                tally[0][(f & LEN_BITS) as usize] += 1;
            }
            tally[1][(b & LEN_BITS) as usize] += 1;
        }
        for (c, (x, y)) in self.count.iter_mut().zip(tally[0].iter().zip(&tally[1])).skip(1) {
            *c = x + y;
        }
        let min_len = self.count.iter().position(|&n| n > 0).unwrap_or(MAX_LEN + 1);
        self.max_len = self.count.iter().rposition(|&n| n > 0).unwrap_or(0);
        if self.max_len > MAX_DECODED_LEN {
            return Err(PizError("Huffman code longer than 56 bits"));
        }
        // Longest first: length l's codes are first[l]..first[l] + count[l]; the next shorter length starts at
        // half their end, which must be whole where shorter codes follow (else a shorter code prefixes one of
        // these) and fit in l bits.
        let mut c = 0u64;
        for l in (1..=MAX_LEN).rev() {
            let end = c + u64::from(self.count[l]);
            if self.count[l] > 0 && end > 1 << l {
                return Err(INVALID_TABLE_ENTRY);
            }
            if l > min_len && end & 1 != 0 {
                return Err(INVALID_TABLE_ENTRY);
            }
            self.first[l] = c;
            c = end >> 1;
        }
        // Every symbol grouped by code length, ascending within a length (so that length l's k-th symbol has the
        // code first[l] + k): length l's at by_length[start[l]..]. Each half of the code list is sorted on its
        // own (the back half's lengths start after the front half's symbols of that length), the two placed
        // alternately, so that a run of equal lengths is two chains of `fill[l] += 1`, not one.
        let mut at = 0u32;
        for (start, &n) in self.start.iter_mut().zip(&self.count) {
            *start = at;
            at += n;
        }
        self.by_length.clear();
        self.by_length.resize(at as usize, 0);
        let mut front_at = self.start;
        let mut back_at = self.start;
        for (b, &x) in back_at.iter_mut().zip(&tally[0]) {
            *b += x;
        }
        let by_length = &mut self.by_length[..];
        for (i, &b) in back.iter().enumerate() {
            if let Some(&f) = front.get(i) {
                put(&mut front_at, f, by_length);
            }
            put(&mut back_at, b, by_length);
        }
        // The codes up to DEC_BITS long cover the slots [first[DEC_BITS], end) without gaps (checked above);
        // below lie the longer codes' prefixes, above (in an incomplete code) no code: both are SPECIAL, length 0.
        let low = self.first[DEC_BITS as usize] as usize;
        let end = match min_len {
            l if l <= DEC_BITS as usize => {
                ((self.first[l] + u64::from(self.count[l])) << (DEC_BITS as usize - l)) as usize
            }
            _ => low,
        };
        if let Some(below) = self.dec.get_mut(..low) {
            below.fill(SPECIAL);
        }
        if let Some(above) = self.dec.get_mut(end.max(low)..) {
            above.fill(SPECIAL);
        }
        // Then length by length: each code of length l fills the 2^(DEC_BITS − l) slots it prefixes, a count
        // the same for the whole length (the short counts as fixed-size stores).
        for l in min_len..=self.max_len.min(DEC_BITS as usize) {
            let n = 1usize << (DEC_BITS as usize - l);
            let from = (self.first[l] as usize) << (DEC_BITS as usize - l);
            let (start, count) = (self.start[l] as usize, self.count[l] as usize);
            // In range: first[l] + count[l] ≤ 2^l, checked above.
            let (Some(syms), Some(slots)) =
                (self.by_length.get(start..start + count), self.dec.get_mut(from..from + count * n))
            else {
                continue;
            };
            let rlc = self.rlc;
            let entry = |sym: u32| (sym << SYM_SHIFT) | l as u32 | if sym == rlc { SPECIAL } else { 0 };
            match n {
                1 => fill_fixed::<1>(slots, syms, entry),
                2 => fill_fixed::<2>(slots, syms, entry),
                4 => fill_fixed::<4>(slots, syms, entry),
                8 => fill_fixed::<8>(slots, syms, entry),
                16 => fill_fixed::<16>(slots, syms, entry),
                _ => {
                    for (slot, &sym) in slots.chunks_exact_mut(n).zip(syms) {
                        slot.fill(entry(sym));
                    }
                }
            }
        }
        // The low bytes apart, for the pair loop.
        for (l, &e) in self.dec_len.iter_mut().zip(self.dec.iter()) {
            *l = e as u8;
        }
        Ok(())
    }

    /// Whether the fast loops may run: a long code and a run byte fit in the window after a refill.
    fn fast(&self) -> bool {
        self.max_len <= MAX_DECODED_LEN - 8
    }

    /// A code longer than [`DEC_BITS`] at the top of `window` (at least [`MAX_DECODED_LEN`] bits valid): its
    /// length is the shortest `l` whose first code is at most the window's first `l` bits (longer codes are
    /// numerically lower; lengths without codes are skipped), its symbol the one that many codes into that length's list.
    #[inline(always)]
    fn long_code(&self, window: u64) -> Result<(u32, u32)> {
        for l in DEC_BITS as usize + 1..=self.max_len {
            if self.count[l] == 0 {
                continue;
            }
            let prefix = window >> (64 - l);
            if prefix >= self.first[l] {
                let k = prefix - self.first[l];
                if k >= u64::from(self.count[l]) {
                    break;
                }
                let sym = self.by_length.get(self.start[l] as usize + k as usize).ok_or(INVALID_CODE)?;
                return Ok((*sym, l as u32));
            }
        }
        Err(INVALID_CODE)
    }
}

/// Fills each `N` slots with the entry of the next symbol.
#[inline(always)]
fn fill_fixed<const N: usize>(slots: &mut [u32], syms: &[u32], entry: impl Fn(u32) -> u32) {
    for (slot, &sym) in slots.chunks_exact_mut(N).zip(syms) {
        if let Ok(slot) = <&mut [u32; N]>::try_from(slot) {
            *slot = [entry(sym); N];
        }
    }
}

/// Puts the symbol of `code` (`symbol << CODE_SHIFT | length`) at its length's next place in `by_length`.
#[inline(always)]
fn put(fill: &mut [u32; MAX_LEN + 1], code: u32, by_length: &mut [u32]) {
    if let Some(next) = fill.get_mut((code & LEN_BITS) as usize) {
        // The cursor moves before the store, so that the compiler need not read it again after.
        let at = *next as usize;
        *next += 1;
        if let Some(slot) = by_length.get_mut(at) {
            *slot = code >> CODE_SHIFT;
        }
    }
}

/// One block's input to [`Piz::decompress`]: its bytes, 16-bit words per sample of each channel, its size.
pub(crate) struct Block<'d> {
    pub(crate) data: &'d [u8],
    pub(crate) sizes: &'d [usize],
    pub(crate) nx: usize,
    pub(crate) ny: usize,
}

/// A prepared block's Huffman-coded bits and what decoding them needs.
struct Coded<'d> {
    input: &'d [u8],
    nbits: u64,
    /// The run-length symbol, iM.
    rlc: u32,
    /// 16-bit words to decode.
    total: usize,
    /// The largest wavelet-domain value (the wavelet's 14- or 16-bit step).
    max_value: u16,
}

/// Bits a first-level code and a run byte take: the fast loops decode while the window holds this many.
const RESERVE: u32 = DEC_BITS + 8;

/// `hufDecode` of one block: codes MSB first; the symbol `rlc` (= iM) repeats the previous value by the next 8
/// bits. The first `nbits` bits of `input` must be whole codes (OpenEXR decodes the same codes; a code reaching
/// into the padding is an error). `n` words are decoded so far.
struct Stream<'a> {
    s: Bits<'a>,
    n: usize,
    nbits: u64,
    rlc: u32,
}

impl<'a> Stream<'a> {
    fn new(c: &Coded<'a>) -> Self {
        Self { s: Bits { input: c.input, pos: 0, window: 0, bits: 0 }, n: 0, nbits: c.nbits, rlc: c.rlc }
    }

    /// Whether 8 more bytes can be read: while they can, every bit in the window comes before the input's last
    /// byte, so inside `nbits`, and codes need no counting.
    #[inline(always)]
    fn can_refill(&self) -> bool {
        self.s.pos + 8 <= self.s.input.len()
    }

    /// One code of the fast loops (the window holds at least [`RESERVE`] bits of a [`Piz::fast`] table).
    /// `Ok(false)`: a long code needs more bits than whole input bytes give, for the checked loop to finish.
    #[inline(always)]
    fn step(&mut self, t: &Piz, out: &mut [u16]) -> Result<bool> {
        let e = t.dec[(self.s.window >> (64 - DEC_BITS)) as usize];
        if e & SPECIAL == 0 {
            self.literal(e, e, out)?;
            return Ok(true);
        }
        if e & LEN_MASK != 0 {
            // The run-length symbol's first-level code.
            self.s.consume(e & LEN_MASK);
        } else {
            if self.s.bits < t.max_len as u32 + 8 {
                // Topped up only from whole bytes inside the input.
                if !self.can_refill() {
                    return Ok(false);
                }
                self.s.refill();
            }
            let (sym, len) = t.long_code(self.s.window)?;
            self.s.consume(len);
            if sym != self.rlc {
                self.push(sym, out)?;
                return Ok(true);
            }
        }
        let run = (self.s.window >> 56) as usize;
        self.s.consume(8);
        repeat(out, &mut self.n, run)?;
        Ok(true)
    }

    /// A literal's first-level entry `e` (not [`SPECIAL`]) and its low byte `len`: its value out, its code
    /// consumed.
    #[inline(always)]
    fn literal(&mut self, len: u32, e: u32, out: &mut [u16]) -> Result<()> {
        // A shift uses its count's low 6 bits: the entry's length.
        self.s.window = self.s.window.wrapping_shl(len);
        self.s.bits -= len & LEN_MASK;
        self.push(e >> SYM_SHIFT, out)
    }

    /// A decoded value out.
    #[inline(always)]
    fn push(&mut self, sym: u32, out: &mut [u16]) -> Result<()> {
        // sym < iM = rlc ≤ 2^16: a 16-bit value.
        *out.get_mut(self.n).ok_or(TOO_MUCH_DATA)? = sym as u16;
        self.n += 1;
        Ok(())
    }

    /// Decodes the rest of the block into `out`: the fast loop, then the last bytes with each code checked
    /// against `nbits`.
    fn finish(mut self, t: &Piz, out: &mut [u16]) -> Result<()> {
        if t.fast() {
            'fast: while self.can_refill() {
                self.s.refill();
                while self.s.bits >= RESERVE {
                    if !self.step(t, out)? {
                        break 'fast;
                    }
                }
            }
        }
        loop {
            let used = self.s.used();
            if used >= self.nbits {
                break;
            }
            self.s.refill();
            let e = t.dec[(self.s.window >> (64 - DEC_BITS)) as usize];
            let (sym, len) =
                if e & LEN_MASK != 0 { (e >> SYM_SHIFT, e & LEN_MASK) } else { t.long_code(self.s.window)? };
            if used + u64::from(len) > self.nbits {
                return Err(INVALID_CODE);
            }
            self.s.consume(len);
            if sym == self.rlc {
                if used + u64::from(len) + 8 > self.nbits {
                    return Err(NOT_ENOUGH_DATA);
                }
                if self.s.bits < 8 {
                    self.s.refill();
                }
                let run = (self.s.window >> 56) as usize;
                self.s.consume(8);
                repeat(out, &mut self.n, run)?;
            } else {
                self.push(sym, out)?;
            }
        }
        if self.n != out.len() {
            return Err(NOT_ENOUGH_DATA);
        }
        Ok(())
    }
}

/// Two streams decoded in one loop, a code of each per step, until either leaves the fast loop; each then
/// finishes alone. An error in one stream ends only that stream.
#[inline(never)]
fn decode_pair(a: (&Piz, &Coded<'_>, &mut [u16]), b: (&Piz, &Coded<'_>, &mut [u16])) -> (Result<()>, Result<()>) {
    let ((ta, ca, oa), (tb, cb, ob)) = (a, b);
    let (mut sa, mut sb) = (Stream::new(ca), Stream::new(cb));
    let (mut ra, mut rb) = (Ok(()), Ok(()));
    if ta.fast() && tb.fast() {
        'pair: loop {
            if sa.s.bits < RESERVE {
                if !sa.can_refill() {
                    break;
                }
                sa.s.refill_whole();
            }
            if sb.s.bits < RESERVE {
                if !sb.can_refill() {
                    break;
                }
                sb.s.refill_whole();
            }
            let (ia, ib) = ((sa.s.window >> (64 - DEC_BITS)) as usize, (sb.s.window >> (64 - DEC_BITS)) as usize);
            let (la, lb) = (u32::from(ta.dec_len[ia]), u32::from(tb.dec_len[ib]));
            // Mostly two literals; anything else takes the general step.
            let steps = if (la | lb) & SPECIAL == 0 {
                (sa.literal(la, ta.dec[ia], oa).map(|()| true), sb.literal(lb, tb.dec[ib], ob).map(|()| true))
            } else {
                (sa.step(ta, oa), sb.step(tb, ob))
            };
            match steps {
                (Ok(true), Ok(true)) => {}
                (Err(e), _) => {
                    ra = Err(e);
                    break 'pair;
                }
                (_, Err(e)) => {
                    rb = Err(e);
                    break 'pair;
                }
                _ => break 'pair,
            }
        }
    }
    (ra.and_then(|()| sa.finish(ta, oa)), rb.and_then(|()| sb.finish(tb, ob)))
}

/// The run-length code: `run` more copies of the last value.
#[inline]
fn repeat(out: &mut [u16], n: &mut usize, run: usize) -> Result<()> {
    if *n + run > out.len() {
        return Err(TOO_MUCH_DATA);
    }
    let prev = *n.checked_sub(1).and_then(|i| out.get(i)).ok_or(NOT_ENOUGH_DATA)?;
    out[*n..*n + run].fill(prev);
    *n += run;
    Ok(())
}

/// An MSB-first bit reader: `window` holds the next `bits` bits at its top (and possibly further stream bits
/// below them); bytes past the input read as 0.
struct Bits<'a> {
    input: &'a [u8],
    pos: usize,
    window: u64,
    bits: u32,
}

impl Bits<'_> {
    /// Bits consumed so far.
    #[inline]
    fn used(&self) -> u64 {
        8 * self.pos as u64 - u64::from(self.bits)
    }

    /// Tops the window up to at least 56 bits: whole bytes, 8 at a time where 8 remain.
    #[inline]
    fn refill(&mut self) {
        if self.pos + 8 <= self.input.len() {
            self.refill_whole();
        } else {
            while self.bits <= 56 {
                let b = self.input.get(self.pos).copied().unwrap_or(0);
                self.window |= u64::from(b) << (56 - self.bits);
                self.pos += 1;
                self.bits += 8;
            }
        }
    }

    /// [`Bits::refill`] where 8 bytes remain: 8 read at once (else nothing).
    #[inline(always)]
    fn refill_whole(&mut self) {
        if let Some(b) = self.input.get(self.pos..self.pos + 8) {
            let v = u64::from_be_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]);
            // Bits below the counted ones are the stream's next bits: or-ing them in again is harmless.
            self.window |= v >> self.bits;
            let k = (63 - self.bits) >> 3;
            self.pos += k as usize;
            self.bits += 8 * k;
        }
    }

    #[inline]
    fn consume(&mut self, n: u32) {
        self.window <<= n;
        self.bits -= n;
    }
}

fn read_u16(data: &[u8]) -> Result<(u16, &[u8])> {
    let (b, rest) = split(data, 2)?;
    Ok((u16::from_le_bytes([b[0], b[1]]), rest))
}

fn split(data: &[u8], n: usize) -> Result<(&[u8], &[u8])> {
    if data.len() < n {
        return Err(PizError("PIZ block is truncated"));
    }
    Ok(data.split_at(n))
}

/// `wdec14`: inverse of the 14-bit wavelet step, `(l, h)` → `(a, b)` with `l = (a + b) >> 1`, `h = a − b`.
#[inline]
fn wdec14(l: u16, h: u16) -> (u16, u16) {
    // OpenEXR computes in int and keeps the low 16 bits: the same as wrapping 16-bit arithmetic.
    let (l, h) = (l as i16, h as i16);
    let a = l.wrapping_add((h & 1) + (h >> 1));
    (a as u16, a.wrapping_sub(h) as u16)
}

/// `wdec16`: inverse of the 16-bit (modulo 2¹⁶) wavelet step.
#[inline]
fn wdec16(l: u16, h: u16) -> (u16, u16) {
    const A_OFFSET: i32 = 1 << 15;
    const MOD_MASK: i32 = (1 << 16) - 1;
    let (m, d) = (i32::from(l), i32::from(h));
    let bb = (m - (d >> 1)) & MOD_MASK;
    let aa = (d + bb - A_OFFSET) & MOD_MASK;
    (aa as u16, bb as u16)
}

/// `wav2Decode`: the inverse 2D wavelet of an `nx × ny` plane, samples `ox` apart in a line and lines `oy` apart,
/// coarsest level first. `mx` is the largest value, choosing the 14-bit step when it is below 2¹⁴.
fn wav2_decode(buf: &mut [u16], nx: usize, ox: usize, ny: usize, oy: usize, mx: u16) {
    if mx < (1 << 14) {
        wav2_decode_with(buf, nx, ox, ny, oy, wdec14);
    } else {
        wav2_decode_with(buf, nx, ox, ny, oy, wdec16);
    }
}

#[inline(always)]
fn wav2_decode_with(buf: &mut [u16], nx: usize, ox: usize, ny: usize, oy: usize, dec: impl Fn(u16, u16) -> (u16, u16)) {
    let n = nx.min(ny);
    let mut p = 1usize;
    while p <= n {
        p <<= 1;
    }
    p >>= 1;
    let mut p2 = p;
    p >>= 1;
    // Every index below is at most (ny−1)·oy + (nx−1)·ox, inside a plane of `ny` lines.
    if buf.len() <= (ny.saturating_sub(1)) * oy + nx.saturating_sub(1) * ox {
        return;
    }
    while p >= 1 {
        if p == 1 && ox == 1 {
            finest_level(buf, nx, ny, oy, &dec);
            break;
        }
        let (ox1, oy1, ox2, oy2) = (ox * p, oy * p, ox * p2, oy * p2);
        let ey = oy * (ny - p2);
        let mut py = 0;
        while py <= ey {
            let ex = py + ox * (nx - p2);
            let mut px = py;
            while px <= ex {
                let (p01, p10) = (px + ox1, px + oy1);
                let p11 = p10 + ox1;
                let (i00, i10) = dec(buf[px], buf[p10]);
                let (i01, i11) = dec(buf[p01], buf[p11]);
                (buf[px], buf[p01]) = dec(i00, i01);
                (buf[p10], buf[p11]) = dec(i10, i11);
                px += ox2;
            }
            if nx & p != 0 {
                let p10 = px + oy1;
                (buf[px], buf[p10]) = dec(buf[px], buf[p10]);
            }
            py += oy2;
        }
        if ny & p != 0 {
            let ex = py + ox * (nx - p2);
            let mut px = py;
            while px <= ex {
                let p01 = px + ox1;
                (buf[px], buf[p01]) = dec(buf[px], buf[p01]);
                px += ox2;
            }
        }
        p2 = p;
        p >>= 1;
    }
}

/// `wav2Decode`'s last, finest level (p = 1) on a plane of single words (ox = 1): each quad is two adjacent words
/// of two adjacent lines, stepped first down each column, then along each line. Both steps are done a whole line
/// at a time, the second on the line's word pairs as 32-bit lanes, so that the compiler vectorizes them; this
/// level is three quarters of the work. `buf` holds the plane (checked by the caller).
#[inline(always)]
fn finest_level(buf: &mut [u16], nx: usize, ny: usize, oy: usize, dec: &impl Fn(u16, u16) -> (u16, u16)) {
    for y in (0..ny - 1).step_by(2) {
        let (top, bottom) = buf[y * oy..].split_at_mut(oy);
        let (top, bottom) = (&mut top[..nx], &mut bottom[..nx]);
        down_columns(top, bottom, dec);
        // The last word of an odd line has no pair.
        along_line(&mut top[..nx & !1], dec);
        along_line(&mut bottom[..nx & !1], dec);
    }
    if ny & 1 != 0 {
        along_line(&mut buf[(ny - 1) * oy..][..nx & !1], dec);
    }
}

/// The step on each column's two words `top[k]`, `bottom[k]` (a function of its own, so that the compiler knows
/// the two lines apart).
#[inline(never)]
fn down_columns(top: &mut [u16], bottom: &mut [u16], dec: &impl Fn(u16, u16) -> (u16, u16)) {
    for (t, b) in top.iter_mut().zip(bottom.iter_mut()) {
        (*t, *b) = dec(*t, *b);
    }
}

/// The step on each word pair of `line` (of even length).
#[inline(never)]
fn along_line(line: &mut [u16], dec: &impl Fn(u16, u16) -> (u16, u16)) {
    let pair = |w: u32| {
        let (a, b) = dec(w as u16, (w >> 16) as u16);
        u32::from(a) | u32::from(b) << 16
    };
    match bytemuck::try_cast_slice_mut::<u16, u32>(line) {
        // Little-endian lanes: a pair's first word is the low half.
        Ok(lanes) if cfg!(target_endian = "little") => lanes.iter_mut().for_each(|w| *w = pair(*w)),
        _ => {
            for t in line.chunks_exact_mut(2) {
                (t[0], t[1]) = dec(t[0], t[1]);
            }
        }
    }
}
