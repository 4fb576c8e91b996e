//! PIZ decompression of one block: OpenEXR's wavelet + Huffman codec (Christian Rouet's PIZ), following
//! OpenEXR's `ImfPizCompressor.cpp` (bitmap, reverse look-up table, per-channel wavelet), `ImfHuf.cpp` (packed code
//! lengths, canonical codes, a 14-bit decoding table with a list for longer codes, zero runs) and `ImfWav.cpp`
//! (the 2D Haar-like wavelet in its 14- and 16-bit forms). The tables are kept in a [`Piz`] and reused block after
//! block, so a block costs its own data, not a fresh 65 537-entry code table.

/// Why a PIZ block is corrupt.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct PizError(pub &'static str);

type Result<T> = std::result::Result<T, PizError>;

const U16_RANGE: usize = 1 << 16;
const BITMAP_SIZE: usize = U16_RANGE >> 3;

/// Literal bits (`HUF_ENCBITS`) and the symbols, one more than the 16-bit values: the run-length code.
const ENC_SIZE: usize = (1 << 16) + 1;
/// Bits resolved by one look-up (`HUF_DECBITS`).
const DEC_BITS: u32 = 14;
const DEC_SIZE: usize = 1 << DEC_BITS;
const DEC_MASK: u64 = DEC_SIZE as u64 - 1;
const SHORT_ZEROCODE_RUN: u64 = 59;
const LONG_ZEROCODE_RUN: u64 = 63;
const SHORTEST_LONG_RUN: u64 = 2 + LONG_ZEROCODE_RUN - SHORT_ZEROCODE_RUN;

/// A decoding-table entry that points into [`Piz::long`] (codes longer than [`DEC_BITS`]).
const LONG: u32 = 1 << 31;
/// A short entry holds `len << LEN_SHIFT | symbol` (symbols need 17 bits, lengths 1..=14).
const LEN_SHIFT: u32 = 24;
const SYM_MASK: u32 = (1 << LEN_SHIFT) - 1;

const NOT_ENOUGH_DATA: PizError = PizError("decoded data are shorter than expected");
const TOO_MUCH_DATA: PizError = PizError("decoded data are longer than expected");
const INVALID_CODE: PizError = PizError("invalid Huffman code");
const INVALID_TABLE_ENTRY: PizError = PizError("invalid Huffman code table entry");
const TABLE_TOO_LONG: PizError = PizError("Huffman code table is longer than expected");
const END_OF_TABLE: PizError = PizError("unexpected end of Huffman code table data");

/// A symbol's canonical Huffman code (an entry of `hcode` in ImfHuf.cpp, kept only for symbols that have one).
#[derive(Clone, Copy)]
struct Code {
    sym: u32,
    len: u32,
    code: u64,
}

/// The reusable state of the decoder (a few hundred kB once grown).
pub(crate) struct Piz {
    /// The symbols of the block's `[im, iM]` with a code, ascending: OpenEXR's 65 537-entry table without its
    /// zeros, so that a block's table costs the symbols it uses.
    codes: Vec<Code>,
    /// 14-bit look-up: 0 (no code), a short code, or [`LONG`] `|` the first index into `long`.
    dec: Vec<u32>,
    /// `(14-bit prefix, code)` of the codes longer than 14 bits, sorted by prefix.
    long: Vec<(u32, Code)>,
    bitmap: Vec<u8>,
    /// Reverse look-up: wavelet-domain value → 16-bit sample (`reverseLutFromBitmap`).
    /// Entries past the block's values are 0, as in OpenEXR; `lut_len` is how many were set.
    lut: Box<[u16; U16_RANGE]>,
    lut_len: usize,
    /// The decoded block, channel after channel, each channel's lines one after another.
    out: Vec<u16>,
}

impl Piz {
    pub(crate) fn new() -> Self {
        Self {
            codes: Vec::new(),
            dec: vec![0; DEC_SIZE],
            long: Vec::new(),
            bitmap: vec![0; BITMAP_SIZE],
            lut: Box::new([0; U16_RANGE]),
            lut_len: 0,
            out: Vec::new(),
        }
    }

    /// Decompresses one PIZ block of `nx × ny` pixels whose channels hold `sizes[c]` 16-bit words per sample
    /// (1 for HALF, 2 for FLOAT and UINT). Returns the samples planar: channel `c` starts at the sum of the earlier
    /// channels' `nx·ny·sizes`, its lines one after another, 32-bit samples as (low, high) little-endian words.
    pub(crate) fn decompress(&mut self, data: &[u8], sizes: &[usize], nx: usize, ny: usize) -> Result<&[u16]> {
        let words_per_pixel: usize = sizes.iter().sum();
        let total = nx.checked_mul(ny).and_then(|n| n.checked_mul(words_per_pixel)).ok_or(TOO_MUCH_DATA)?;
        let (min_nz, rest) = read_u16(data)?;
        let (max_nz, rest) = read_u16(rest)?;
        let (min_nz, max_nz) = (usize::from(min_nz), usize::from(max_nz));
        if min_nz >= BITMAP_SIZE || max_nz >= BITMAP_SIZE {
            return Err(PizError("PIZ bitmap range out of bounds"));
        }
        let mut rest = rest;
        self.bitmap.fill(0);
        if min_nz <= max_nz {
            let n = max_nz - min_nz + 1;
            let (bits, r) = split(rest, n)?;
            self.bitmap[min_nz..=max_nz].copy_from_slice(bits);
            rest = r;
        }
        let max_value = self.reverse_lut(min_nz, max_nz);
        let (len, rest) = split(rest, 4)?;
        let len = i32::from_le_bytes([len[0], len[1], len[2], len[3]]);
        let len = usize::try_from(len).map_err(|_| PizError("negative PIZ data length"))?;
        let huff = rest.get(..len).ok_or(PizError("PIZ data length exceeds the block"))?;

        let mut out = std::mem::take(&mut self.out);
        out.clear();
        out.resize(total, 0);
        let decoded = self.huf_uncompress(huff, &mut out);
        if let Err(e) = decoded {
            self.out = out;
            return Err(e);
        }
        // ImfPizCompressor.cpp: each channel (and each 16-bit half of a 32-bit channel) is a wavelet-coded plane.
        let mut start = 0;
        for &size in sizes {
            let n = nx * ny * size;
            if let Some(plane) = out.get_mut(start..start + n) {
                for j in 0..size {
                    if let Some(p) = plane.get_mut(j..) {
                        wav2_decode(p, nx, size, ny, nx * size, max_value);
                    }
                }
            }
            start += n;
        }
        for v in out.iter_mut() {
            *v = self.lut[usize::from(*v)];
        }
        self.out = out;
        Ok(&self.out)
    }

    /// `reverseLutFromBitmap`: the sorted values present (0 always), returning the largest wavelet-domain value.
    fn reverse_lut(&mut self, min_nz: usize, max_nz: usize) -> u16 {
        let mut k = 1;
        self.lut[0] = 0;
        if min_nz <= max_nz {
            for (b, &byte) in self.bitmap.iter().enumerate().take(max_nz + 1).skip(min_nz) {
                let mut bits = if b == 0 { byte & !1 } else { byte };
                while bits != 0 {
                    // At most 2^16 - 1 values besides 0: k stays below U16_RANGE.
                    if let Some(slot) = self.lut.get_mut(k) {
                        *slot = (b * 8) as u16 | bits.trailing_zeros() as u16;
                    }
                    k += 1;
                    bits &= bits - 1;
                }
            }
        }
        if let Some(stale) = self.lut.get_mut(k..self.lut_len) {
            stale.fill(0);
        }
        self.lut_len = k;
        (k - 1) as u16
    }

    /// `hufUncompress`: the 20-byte header (im, iM, table length, bit count, 0), the packed code lengths, the bits.
    fn huf_uncompress(&mut self, data: &[u8], out: &mut [u16]) -> Result<()> {
        if data.len() < 20 {
            return Err(if out.is_empty() { PizError("missing Huffman header") } else { NOT_ENOUGH_DATA });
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
        self.canonical_table();
        self.build_dec_table()?;
        self.decode(&rest[..nbytes], nbits, i_max as u32, out)
    }

    /// `hufUnpackEncTable`: 6-bit code lengths, 59..=62 a short run of zero lengths, 63 + 8 bits a long one.
    /// Keeps the symbols with a non-zero length in [`Piz::codes`]; returns the bytes consumed.
    fn unpack_enc_table(&mut self, data: &[u8], im: usize, i_max: usize) -> Result<usize> {
        self.codes.clear();
        let (mut c, mut lc, mut p) = (0u64, 0u32, 0usize);
        let mut bits = |n: u32| -> Result<u64> {
            while lc < n {
                let byte = *data.get(p).ok_or(END_OF_TABLE)?;
                p += 1;
                c = (c << 8) | u64::from(byte);
                lc += 8;
            }
            lc -= n;
            Ok((c >> lc) & ((1 << n) - 1))
        };
        let mut i = im;
        while i <= i_max {
            let l = bits(6)?;
            let zeros = if l == LONG_ZEROCODE_RUN {
                (bits(8)? + SHORTEST_LONG_RUN) as usize
            } else if l >= SHORT_ZEROCODE_RUN {
                (l - SHORT_ZEROCODE_RUN + 2) as usize
            } else {
                if l > 0 {
                    self.codes.push(Code { sym: i as u32, len: l as u32, code: 0 });
                }
                i += 1;
                continue;
            };
            if i + zeros > i_max + 1 {
                return Err(TABLE_TOO_LONG);
            }
            i += zeros;
        }
        Ok(p)
    }

    /// `hufCanonicalCodeTable`: shorter codes are numerically higher; equal lengths count up with the symbol.
    fn canonical_table(&mut self) {
        let mut n = [0u64; 59];
        for c in &self.codes {
            n[c.len as usize] += 1;
        }
        let mut c = 0u64;
        for v in n.iter_mut().skip(1).rev() {
            let next = (c + *v) >> 1;
            *v = c;
            c = next;
        }
        for c in &mut self.codes {
            let l = c.len as usize;
            c.code = n[l];
            n[l] += 1;
        }
    }

    /// `hufBuildDecTable`: short codes fill every 14-bit slot they prefix; longer codes share their prefix's slot.
    fn build_dec_table(&mut self) -> Result<()> {
        self.dec.fill(0);
        self.long.clear();
        for &code in &self.codes {
            let (c, l, sym) = (code.code, code.len, code.sym);
            if c >> l != 0 {
                return Err(INVALID_TABLE_ENTRY);
            }
            if l > DEC_BITS {
                let prefix = (c >> (l - DEC_BITS)) as usize;
                if self.dec.get(prefix).copied().unwrap_or(1) != 0 {
                    return Err(INVALID_TABLE_ENTRY);
                }
                self.long.push((prefix as u32, code));
            } else if l > 0 {
                let start = (c << (DEC_BITS - l)) as usize;
                let slots = self.dec.get_mut(start..start + (1 << (DEC_BITS - l))).ok_or(INVALID_TABLE_ENTRY)?;
                if slots.iter().any(|&s| s != 0) {
                    return Err(INVALID_TABLE_ENTRY);
                }
                slots.fill((l << LEN_SHIFT) | sym);
            }
        }
        // Symbols stay in ascending order within a prefix (a stable sort), as OpenEXR appends them.
        self.long.sort_by_key(|&(prefix, _)| prefix);
        let mut last = u32::MAX;
        for (k, &(prefix, _)) in self.long.iter().enumerate() {
            if prefix != last {
                let slot = &mut self.dec[prefix as usize];
                if *slot != 0 {
                    return Err(INVALID_TABLE_ENTRY);
                }
                *slot = LONG | k as u32;
                last = prefix;
            }
        }
        Ok(())
    }

    /// `hufDecode`: codes MSB first; the symbol `rlc` (= iM) repeats the previous value by the next 8 bits.
    fn decode(&self, input: &[u8], nbits: usize, rlc: u32, out: &mut [u16]) -> Result<()> {
        let mut s = Bits { input, pos: 0, c: 0, lc: 0 };
        let mut n = 0usize;
        // OpenEXR reads a byte and decodes while 14 bits are buffered; reading up to 7 bytes at once and decoding
        // the same way gives the same codes (only the low `lc` bits of `c` are ever used).
        while s.pos < input.len() {
            s.refill()?;
            while s.lc >= DEC_BITS {
                let e = self.dec[((s.c >> (s.lc - DEC_BITS)) & DEC_MASK) as usize];
                let sym = if e & LONG == 0 {
                    let len = e >> LEN_SHIFT;
                    if len == 0 {
                        return Err(INVALID_CODE);
                    }
                    s.lc -= len;
                    e & SYM_MASK
                } else {
                    self.long_code(e & !LONG, &mut s)?
                };
                put(sym, rlc, &mut s, out, &mut n)?;
            }
        }
        let skip = (8 - (nbits % 8) as u32) & 7;
        s.c >>= skip;
        s.lc = s.lc.checked_sub(skip).ok_or(INVALID_CODE)?;
        while s.lc > 0 {
            let e = self.dec[((s.c << (DEC_BITS - s.lc)) & DEC_MASK) as usize];
            let len = e >> LEN_SHIFT;
            if e & LONG != 0 || len == 0 || len > s.lc {
                return Err(INVALID_CODE);
            }
            s.lc -= len;
            put(e & SYM_MASK, rlc, &mut s, out, &mut n)?;
        }
        if n != out.len() {
            return Err(NOT_ENOUGH_DATA);
        }
        Ok(())
    }

    /// The long code whose full bits match, among those sharing the 14-bit prefix starting at `long[first]`.
    fn long_code(&self, first: u32, s: &mut Bits<'_>) -> Result<u32> {
        let prefix = self.long.get(first as usize).ok_or(INVALID_CODE)?.0;
        for &(p, Code { sym, len: l, code }) in self.long.iter().skip(first as usize) {
            if p != prefix {
                break;
            }
            while s.lc < l && s.pos < s.input.len() {
                s.byte()?;
            }
            if s.lc >= l && (s.c >> (s.lc - l)) & ((1u64 << l) - 1) == code {
                s.lc -= l;
                return Ok(sym);
            }
        }
        Err(INVALID_CODE)
    }
}

/// The bit reader of `hufDecode`: `c` holds the last bytes read, its low `lc` bits not yet consumed.
struct Bits<'a> {
    input: &'a [u8],
    pos: usize,
    c: u64,
    lc: u32,
}

impl Bits<'_> {
    /// Buffers 1 to 7 more bytes (at least one; as many as fit in 64 bits where 8 remain).
    #[inline]
    fn refill(&mut self) -> Result<()> {
        match self.input.get(self.pos..self.pos + 8) {
            Some(b) if self.lc <= 56 - 8 => {
                let k = (63 - self.lc) / 8;
                let v = u64::from_be_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]);
                self.c = (self.c << (8 * k)) | (v >> (64 - 8 * k));
                self.pos += k as usize;
                self.lc += 8 * k;
                Ok(())
            }
            _ => self.byte(),
        }
    }

    #[inline]
    fn byte(&mut self) -> Result<()> {
        let b = *self.input.get(self.pos).ok_or(NOT_ENOUGH_DATA)?;
        self.pos += 1;
        self.c = (self.c << 8) | u64::from(b);
        self.lc += 8;
        Ok(())
    }
}

/// `getCode`: one symbol, or a run of the previous one.
#[inline]
fn put(sym: u32, rlc: u32, s: &mut Bits<'_>, out: &mut [u16], n: &mut usize) -> Result<()> {
    if sym == rlc {
        if s.lc < 8 {
            s.byte()?;
        }
        s.lc -= 8;
        let run = usize::from((s.c >> s.lc) as u8);
        if *n + run > out.len() {
            return Err(TOO_MUCH_DATA);
        }
        if *n == 0 {
            return Err(NOT_ENOUGH_DATA);
        }
        let v = out[*n - 1];
        out[*n..*n + run].fill(v);
        *n += run;
    } else {
        let slot = out.get_mut(*n).ok_or(TOO_MUCH_DATA)?;
        *slot = u16::try_from(sym).map_err(|_| INVALID_CODE)?;
        *n += 1;
    }
    Ok(())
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
    let hi = i32::from(h as i16);
    let ai = i32::from(l as i16) + (hi & 1) + (hi >> 1);
    (ai as i16 as u16, (ai - hi) as i16 as u16)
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
