//! The model file format, version 1 ([`FORMAT_VERSION`]), and its constants.
//!
//! A plain safetensors file (8-byte little-endian header length, a JSON header, then the raw little-endian,
//! C-order tensor data), readable by any safetensors implementation. For a model whose factor modes are named
//! `NAME_1 … NAME_N` (for a BTF: `illum`, then `view`) it holds these tensors:
//!
//! | tensor          | dtype       | shape                         | contents                                        |
//! |-----------------|-------------|-------------------------------|-------------------------------------------------|
//! | `basis`         | F32 or F16  | `[texels, R_1, …, R_N]`       | the TensorTextures basis T (eq. 7), texel-major |
//! | `u.NAME`        | F64         | `[samples_n, R_n]`            | the mode matrix Û_n; row i represents sample i  |
//! | `sigma.NAME`    | F64         | `[k_n]`, `k_n ≤ samples_n`    | the mode's singular values, descending          |
//! | `directions.NAME` | F64       | `[samples_n, 2]`              | sample i's direction: θ, φ **in degrees**       |
//!
//! A **joint** mode merges several data-tensor modes into one (PCA, the paper's Fig. 8 baseline:
//! [`tt_core::FactorMode::merges`]). It is named after them, joined by `*` (`illum*view`; no plain mode name holds a
//! `*`), and for a PCA model it is the only mode (`modes` = `illum*view`):
//!
//! | tensor                  | dtype      | shape                 | contents                                            |
//! |-------------------------|------------|-----------------------|-----------------------------------------------------|
//! | `basis`                 | F32 or F16 | `[texels, K]`         | the K eigentextures scaled so that basis × u = image |
//! | `u.illum*view`          | F64        | `[n_illum · n_view, K]` | the coefficient rows; light il, view iv at row `il · n_view + iv` (the data tensor's flat order) |
//! | `sigma.illum*view`      | F64        | `[k]`, `k ≤ samples`  | the singular values of the images, descending       |
//! | `directions.illum`, `directions.view` | F64 | `[n, 2]`       | the merged modes' directions, as above (no `directions.illum*view`) |
//!
//! Loading checks that `K ≤ samples`, that the rows of `u.NAME` are exactly the product of the merged modes'
//! direction counts, and that every merged mode's `directions.*` is present, each failure a
//! [`ModelFileError::Tensor`](super::ModelFileError::Tensor) naming the file and tensor.
//!
//! `texels = width · height · channels`, and texel `t = (row · width + col) · channels + c` with image row 0 at
//! the top. θ is the polar angle from the surface normal, in `[0°, 90°)`; φ the azimuth counter-clockwise from
//! the texture's +x axis (image columns), in `[0°, 360°)`. Degrees are for people reading the file; in code
//! angles are radians. Saving writes, of the few `f64`s nearest `θ·180/π`, the shortest one whose
//! `to_radians()` is exactly θ, so models whose directions came from degrees (file names, manifests) load back
//! bit for bit.
//!
//! The file is laid out as `safetensors::serialize` lays it out (a unit test compares the header with its output),
//! streamed without buffering the basis: data ordered by descending dtype alignment, then name, so the small F64
//! tensors come first and the (possibly multi-gigabyte) basis last, at an 8-byte-aligned offset, which lets
//! [`load_model`](super::load_model) use the mapped bytes in place. The metadata keys are sorted, and the header
//! JSON is padded with spaces (as the safetensors format allows) to a length fixed by the tensors alone: their
//! entries plus [`META_ROOM`] bytes for the metadata, rounded up to 8. So a fit can write the
//! header first, stream the basis as it computes it, and rewrite the header in place once its time and checksum
//! are known ([`ModelWriter`](super::ModelWriter)); `save_model` writes the same bytes.
//!
//! The header's `__metadata__` (a string → string map) holds:
//!
//! | key | value |
//! |-----|-------|
//! | `format` | `tensortextures` |
//! | `format_version` | `1` ([`FORMAT_VERSION`]) |
//! | `modes` | the mode names in data-tensor order, comma-separated (`illum,view`) |
//! | `width`, `height`, `channels` | the sample images' geometry |
//! | `encoding` | `unorm8`, `unorm16` or `float` ([`ValueEncoding::name`](tt_core::ValueEncoding::name)) |
//! | `linearized` | `true` when sRGB input was linearised before fitting |
//! | `data_norm_sq`, `error_sq`, `error_bound_sq` | [`FitStats`](tt_core::FitStats) (f64, shortest round-trip decimal) |
//! | `iterations` | HOOI iterations run |
//! | `tool_version` | the writing program's version |
//! | `source` | where the data came from (optional) |
//! | `x.KEY` | free-form extras ([`ModelMeta::extra`](super::ModelMeta::extra)) |
//! | `checksum` | 16 lowercase hex digits, see below |
//!
//! A rendered image for sampled light `il` and view `iv` (row indices into `directions.illum` and
//! `directions.view`) is `d = T ×₂ Û_illum[il] ×₃ Û_view[iv]` (eq. 8). In Python (values on the model's scale:
//! `[0, 1]` for 8/16-bit input, linear when `linearized` is `true`):
//!
//! A PCA model's image of that sample is `d = T · u.illum*view[il · n_view + iv]`. For either kind:
//!
//! ```python
//! import numpy as np, safetensors, safetensors.numpy; p = "model.safetensors"
//! m = safetensors.numpy.load_file(p); meta = safetensors.safe_open(p, "np").metadata(); T = m["basis"].astype(np.float64)
//! if meta["modes"] == "illum*view":  # PCA: one joint mode, row il · n_view + iv
//!     d = T @ m["u.illum*view"][il * len(m["directions.view"]) + iv]
//! else:                              # TensorTextures (modes=illum,view), eq. 8
//!     d = np.einsum('tij,i,j->t', T, m["u.illum"][il], m["u.view"][iv])
//! d = d.reshape(int(meta["height"]), int(meta["width"]), int(meta["channels"]))
//! ```
//!
//! # Checksum
//!
//! `checksum` guards against changes that still parse (a flipped bit in the basis is usually a finite float).
//! It is XXH64 (seed 0) of a byte string M built as follows, where `le(x)` is x as a little-endian u64 and
//! `str(s) = le(len(s)) ‖ s`:
//!
//! 1. M starts with `str("tensortextures-checksum-v1")`;
//! 2. for each metadata entry except `checksum`, sorted by key (bytewise): `str(key) ‖ str(value)`;
//! 3. for each tensor, sorted by name: `str(name) ‖ str(dtype) ‖ le(ndim) ‖ le(dim)… ‖ le(byte length)`, then
//!    `le(XXH64(chunk, 0))` for each consecutive 1 MiB (1 048 576-byte) chunk of its data (the last one shorter).
//!
//! The chunk hashes are computed in parallel, so checking a multi-gigabyte basis runs at memory bandwidth. The
//! same check in Python (with the `xxhash` package):
//!
//! ```python
//! import json, struct, xxhash
//! b = open("model.safetensors", "rb").read(); n = struct.unpack("<Q", b[:8])[0]
//! h = json.loads(b[8:8 + n]); data = b[8 + n:]; meta = h.pop("__metadata__")
//! le = lambda x: struct.pack("<Q", x); s = lambda t: le(len(t.encode())) + t.encode()
//! M = s("tensortextures-checksum-v1")
//! for k in sorted(meta, key=str.encode):
//!     if k != "checksum": M += s(k) + s(meta[k])
//! for name in sorted(h, key=str.encode):
//!     (a, e), dtype, shape = h[name]["data_offsets"], h[name]["dtype"], h[name]["shape"]; t = data[a:e]
//!     M += s(name) + s(dtype) + le(len(shape)) + b"".join(map(le, shape)) + le(e - a)
//!     M += b"".join(le(xxhash.xxh64(t[c:c + (1 << 20)]).intdigest()) for c in range(0, len(t), 1 << 20))
//! assert xxhash.xxh64(M).hexdigest() == meta["checksum"]
//! ```

/// The model file format version this build writes and reads.
pub const FORMAT_VERSION: u32 = 1;

/// The value of the `format` metadata entry.
pub const FORMAT_TAG: &str = "tensortextures";

/// Prefix of the metadata keys holding [`ModelMeta::extra`](super::ModelMeta::extra) entries.
pub(super) const EXTRA_PREFIX: &str = "x.";

/// Bytes per checksum chunk.
pub(super) const CHUNK: usize = 1 << 20;

/// Domain separator at the start of the checksum input.
pub(super) const CHECKSUM_DOMAIN: &str = "tensortextures-checksum-v1";

/// Metadata keys written by [`save_model`] itself (everything else but `x.*` is ignored on load).
pub(super) const KEY_FORMAT: &str = "format";
pub(super) const KEY_VERSION: &str = "format_version";
pub(super) const KEY_MODES: &str = "modes";
pub(super) const KEY_CHECKSUM: &str = "checksum";

/// Bytes the header holds for the metadata: the header is the JSON padded with spaces to a length that depends on
/// the tensors alone (their entries plus this room, rounded up to 8), so that a streamed writer can reserve it
/// before the metadata it learns at the end (the fit time, the checksum) and rewrite it in place.
pub const META_ROOM: usize = 16 * 1024;
