//! Atomic file writes, and the image writers built on them ([`images`]: PNG 8/16-bit, JPEG, OpenEXR, animated
//! GIF).
//!
//! Every output goes through [`write_atomic`]: the bytes are written to a temporary file in the destination's
//! folder (`.<name>.tmp-<pid>-<counter>`), flushed, synced, and renamed over the destination, so a reader never
//! sees a half-written file and a failed write leaves nothing behind (the temporary file is removed on error).
//! A process killed mid-write (SIGKILL, OOM killer) cannot remove its temporary file; the next write of the same
//! destination removes such stale temporaries, those whose process is gone ([`remove_stale_temporaries`]).
//!
//! Image values are interleaved row-major with row 0 at the top of the image (the workspace convention: texture +y
//! points up the image). Channel counts: 1 (grey), 2 (grey + alpha), 3 (RGB), 4 (RGBA).

mod atomic;
mod error;
pub mod images;
mod writeback;

pub use atomic::{remove_stale_temporaries, temporary_path, write_atomic, write_atomic_bytes};
pub use error::WriteError;
pub use images::{srgb_decode, srgb_encode, write_gif, write_image, ExrCompression, ImageFileFormat};
pub(crate) use writeback::Writeback;
