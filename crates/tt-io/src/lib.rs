//! # tt-io: BTF image folders in, images and model files out
//!
//! - [`dataset`]: discovers a folder of rectified sample images (manifest or UBO2003/UTIA-style names), validates
//!   it, and decodes it in parallel straight into the data tensor;
//! - [`write`]: PNG (8/16-bit), JPEG and OpenEXR writers, all written to a temporary file and renamed;
//! - [`model_file`]: the safetensors model file, loaded through a memory map and validated before use.
#![deny(missing_docs)]

pub mod dataset;
pub mod model_file;
pub mod write;
