//! A direct read of single-part scan-line OpenEXR files into our interleaved `f32` values: the exr crate's block
//! API reads the header and the chunks, PIZ blocks go through our own decoder ([`piz`], two blocks at a time, its
//! tables reused per thread), other compressions through the exr crate's block decompression, and the samples are
//! converted straight into the output, blocks in parallel. Other files (tiled, deep, multi-part, subsampled) take
//! the exr crate's image read.

mod piz;

use std::cell::RefCell;

use exr::block::chunk::{Chunk, CompressedBlock};
use exr::block::reader::ChunksReader;
use exr::meta::attribute::{IntegerBounds, SampleType};
use exr::meta::header::Header;
use exr::meta::{BlockDescription, MetaData};
use exr::prelude::f16;
use rayon::prelude::*;

thread_local! {
    /// Two decoders per thread: blocks are decoded in pairs ([`piz::Piz::decompress_pair`]).
    static PIZ: RefCell<[piz::Piz; 2]> = RefCell::new([piz::Piz::new(), piz::Piz::new()]);
}

/// Whether [`read_scan_lines`] reads this file: one scan-line, non-deep part, every channel at full resolution.
pub(crate) fn supported(meta: &MetaData) -> bool {
    match meta.headers.as_slice() {
        [h] => {
            !h.deep
                && matches!(h.blocks, BlockDescription::ScanLines)
                && h.channels.list.iter().all(|c| c.sampling.x() == 1 && c.sampling.y() == 1)
        }
        _ => false,
    }
}

/// Reads every block of a [`supported`] file into `dst` (`(row·width + col)·picked.len() + k` holds channel
/// `picked[k]`, row 0 at the top of the data window). Returns the number of non-finite values written. Errors are
/// messages for the caller to attach the path to.
pub(crate) fn read_scan_lines<R: std::io::Read + std::io::Seek>(
    reader: exr::block::reader::Reader<R>,
    picked: &[usize],
    dst: &mut [f32],
) -> Result<usize, String> {
    let mut chunks = reader.all_chunks(false).map_err(|e| e.to_string())?;
    let list: Vec<Chunk> = (&mut chunks).collect::<exr::error::Result<_>>().map_err(|e| e.to_string())?;
    let header = chunks.meta_data().headers.first().ok_or("no image layer")?;
    let (width, height) = (header.layer_size.width(), header.layer_size.height());
    let nc = picked.len();
    if dst.len() != width * height * nc {
        return Err("output size differs from the header".into());
    }
    let layout = Layout::of(header, picked);

    let mut blocks = Vec::with_capacity(list.len());
    for chunk in list {
        if chunk.layer_index != 0 {
            return Err("block of a layer that does not exist".into());
        }
        let tile = header.get_block_data_indices(&chunk.compressed_block).map_err(|e| e.to_string())?;
        let bounds = header.get_absolute_block_pixel_coordinates(tile).map_err(|e| e.to_string())?;
        bounds.validate(Some(header.layer_size)).map_err(|e| e.to_string())?;
        bounds.validate(Some(header.max_block_pixel_size())).map_err(|e| e.to_string())?;
        let CompressedBlock::ScanLine(block) = chunk.compressed_block else {
            return Err("a tile block in a scan-line file".into());
        };
        blocks.push((bounds, block.compressed_pixels_le));
    }
    // The blocks, in line order, must cover the image once: each then owns its own rows of `dst`.
    blocks.sort_by_key(|(b, _)| b.position.y());
    let mut work = Vec::with_capacity(blocks.len());
    let mut rest = dst;
    let mut next_y = 0usize;
    for (bounds, bytes) in blocks {
        let y = usize::try_from(bounds.position.y()).map_err(|_| "negative block position")?;
        if y != next_y || bounds.position.x() != 0 || bounds.size.width() != width {
            return Err(format!(
                "scan-line blocks do not cover the image once (a block at line {y}, expected {next_y})"
            ));
        }
        let rows = bounds.size.height();
        let (mine, r) = std::mem::take(&mut rest).split_at_mut(rows * width * nc);
        rest = r;
        next_y = y + rows;
        work.push((bounds, bytes, mine));
    }
    if next_y != height {
        return Err(format!("scan-line blocks end at line {next_y} of {height}"));
    }
    // Blocks two at a time, so that PIZ blocks are decoded in pairs.
    let mut pairs = Vec::with_capacity(work.len().div_ceil(2));
    let mut blocks = work.into_iter();
    while let Some(first) = blocks.next() {
        pairs.push((first, blocks.next()));
    }
    let counts: Vec<[Result<usize, String>; 2]> = pairs.into_par_iter().map(|(a, b)| layout.decode_two(a, b)).collect();
    counts.into_iter().flatten().sum()
}

/// A block to decode: where it lies, its bytes, its rows of the output.
type Work<'o> = (IntegerBounds, Vec<u8>, &'o mut [f32]);

/// What every block of a file shares.
struct Layout<'h> {
    header: &'h Header,
    /// Each channel's sample type, and its 16-bit words per sample in PIZ's planes.
    types: Vec<SampleType>,
    sizes: Vec<usize>,
    /// Each channel's output slot, if kept, and the kept channels' count.
    slots: Vec<Option<usize>>,
    nc: usize,
}

impl<'h> Layout<'h> {
    fn of(header: &'h Header, picked: &[usize]) -> Self {
        let types: Vec<SampleType> = header.channels.list.iter().map(|c| c.sample_type).collect();
        let sizes = types.iter().map(|t| t.bytes_per_sample() / 2).collect();
        let slots = (0..types.len()).map(|ci| picked.iter().position(|&p| p == ci)).collect();
        Self { header, types, sizes, slots, nc: picked.len() }
    }

    /// Bytes of the block at `bounds` stored without compression (as it is when compressing would not shrink it).
    fn raw_bytes(&self, bounds: &IntegerBounds) -> usize {
        bounds.size.width() * bounds.size.height() * self.header.channels.bytes_per_pixel
    }

    /// Whether `bytes` are a PIZ-compressed block.
    fn is_piz(&self, bounds: &IntegerBounds, bytes: &[u8]) -> bool {
        self.header.compression == exr::compression::Compression::PIZ && bytes.len() != self.raw_bytes(bounds)
    }

    /// The PIZ decoder's view of a block.
    fn piz_block<'d>(&'d self, bounds: &IntegerBounds, data: &'d [u8]) -> piz::Block<'d> {
        piz::Block { data, sizes: &self.sizes, nx: bounds.size.width(), ny: bounds.size.height() }
    }

    /// Maps a decompressed PIZ block into its rows `out`, or names the decoder's error.
    fn scatter_piz(
        &self,
        planes: piz::Result<piz::Planes<'_>>,
        bounds: &IntegerBounds,
        out: &mut [f32],
    ) -> Result<usize, String> {
        let planes = planes.map_err(|e| format!("compressed PIZ data ({})", e.0))?;
        Ok(scatter_planes(&planes, &self.types, &self.slots, bounds.size.width(), bounds.size.height(), self.nc, out))
    }

    /// Decodes two blocks (the second may be absent: `Ok(0)`), PIZ blocks interleaved, each error naming its block.
    fn decode_two(&self, a: Work<'_>, b: Option<Work<'_>>) -> [Result<usize, String>; 2] {
        let at = |bounds: IntegerBounds| move |e: String| format!("block at line {}: {e}", bounds.position.y());
        match b {
            Some((bb, bytes_b, out_b)) if self.is_piz(&a.0, &a.1) && self.is_piz(&bb, &bytes_b) => {
                let (ba, bytes_a, out_a) = a;
                PIZ.with(|p| {
                    let mut p = p.borrow_mut();
                    let [pa, pb] = &mut *p;
                    let (blk_a, blk_b) = (self.piz_block(&ba, &bytes_a), self.piz_block(&bb, &bytes_b));
                    let (ra, rb) = piz::Piz::decompress_pair(pa, pb, &blk_a, &blk_b);
                    [self.scatter_piz(ra, &ba, out_a).map_err(at(ba)), self.scatter_piz(rb, &bb, out_b).map_err(at(bb))]
                })
            }
            b => {
                let (ba, bytes_a, out_a) = a;
                let ra = self.decode_block(ba, bytes_a, out_a).map_err(at(ba));
                let rb = b.map_or(Ok(0), |(bb, bytes_b, out_b)| self.decode_block(bb, bytes_b, out_b).map_err(at(bb)));
                [ra, rb]
            }
        }
    }

    /// Decodes one block into its rows `out`.
    fn decode_block(&self, bounds: IntegerBounds, bytes: Vec<u8>, out: &mut [f32]) -> Result<usize, String> {
        let (w, h) = (bounds.size.width(), bounds.size.height());
        let (types, slots, nc) = (&self.types, &self.slots, self.nc);
        let expected = self.raw_bytes(&bounds);
        if bytes.len() == expected {
            // Stored without compression (always so when it would not have been smaller).
            return Ok(scatter_lines(&bytes, types, slots, w, h, nc, out, true));
        }
        if self.is_piz(&bounds, &bytes) {
            return PIZ.with(|p| {
                let mut p = p.borrow_mut();
                let planes = p[0].decompress(&self.piz_block(&bounds, &bytes));
                self.scatter_piz(planes, &bounds, out)
            });
        }
        let header = self.header;
        let ne = header
            .compression
            .decompress_image_section_from_le(header, bytes, bounds, false)
            .map_err(|e| e.to_string())?;
        if ne.len() != expected {
            return Err("decompressed data has the wrong size".into());
        }
        Ok(scatter_lines(&ne, types, slots, w, h, nc, out, false))
    }
}

/// One sample's value from its bytes (HALF: 2, FLOAT: 4), little-endian or native-endian.
#[inline]
fn sample(t: SampleType, b: &[u8], le: bool) -> f32 {
    match (t, b) {
        (SampleType::F16, &[a, c]) => {
            f16::from_bits(if le { u16::from_le_bytes([a, c]) } else { u16::from_ne_bytes([a, c]) }).to_f32()
        }
        (SampleType::F32, &[a, c, d, e]) => {
            if le {
                f32::from_le_bytes([a, c, d, e])
            } else {
                f32::from_ne_bytes([a, c, d, e])
            }
        }
        _ => 0.0,
    }
}

/// Copies line-interleaved block bytes (each line: each channel's `w` samples) into `out`.
#[allow(clippy::too_many_arguments)]
fn scatter_lines(
    bytes: &[u8],
    types: &[SampleType],
    slots: &[Option<usize>],
    w: usize,
    h: usize,
    nc: usize,
    out: &mut [f32],
    le: bool,
) -> usize {
    let mut bad = 0;
    let mut at = 0;
    for row in 0..h {
        let line = &mut out[row * w * nc..(row + 1) * w * nc];
        for (&t, &slot) in types.iter().zip(slots) {
            let sb = t.bytes_per_sample();
            let src = &bytes[at..at + w * sb];
            at += w * sb;
            if let Some(k) = slot {
                for (d, s) in line.iter_mut().skip(k).step_by(nc).zip(src.chunks_exact(sb)) {
                    *d = sample(t, s, le);
                    bad += usize::from(!d.is_finite());
                }
            }
        }
    }
    bad
}

/// Maps PIZ's planar 16-bit words (channel after channel, line after line; 32-bit samples as low, high words)
/// through the block's reverse look-up table into `out`, HALF samples through its `f32` form: one pass per sample.
fn scatter_planes(
    planes: &piz::Planes<'_>,
    types: &[SampleType],
    slots: &[Option<usize>],
    w: usize,
    h: usize,
    nc: usize,
    out: &mut [f32],
) -> usize {
    let (lut, lut_f32) = (planes.lut, planes.lut_f32);
    let mut bad = 0;
    let mut start = 0;
    for (&t, &slot) in types.iter().zip(slots) {
        let size = t.bytes_per_sample() / 2;
        let Some(plane) = planes.words.get(start..start + w * h * size) else { break };
        start += w * h * size;
        let Some(k) = slot else { continue };
        for (src, line) in plane.chunks_exact(w * size).zip(out.chunks_exact_mut(w * nc)) {
            match t {
                SampleType::F16 => {
                    for (d, &v) in line.chunks_exact_mut(nc).zip(src) {
                        d[k] = lut_f32[usize::from(v)];
                    }
                    if !planes.all_finite {
                        bad += line.chunks_exact(nc).filter(|d| !d[k].is_finite()).count();
                    }
                }
                SampleType::F32 => {
                    for (d, s) in line.chunks_exact_mut(nc).zip(src.chunks_exact(2)) {
                        let (lo, hi) = (lut[usize::from(s[0])], lut[usize::from(s[1])]);
                        d[k] = f32::from_bits(u32::from(lo) | u32::from(hi) << 16);
                        bad += usize::from(!d[k].is_finite());
                    }
                }
                SampleType::U32 => {}
            }
        }
    }
    bad
}
