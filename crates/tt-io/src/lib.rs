//! # tt-io: BTF image folders in, images and model files out
//!
//! - [`budget`]: the memory budget that input-sized allocations are checked against before they are made;
//! - [`dataset`]: discovers a folder of rectified sample images (manifest or UBO2003/UTIA-style names), validates
//!   it, and decodes it in parallel straight into the data tensor;
//! - [`mod@write`]: PNG (8/16-bit), JPEG and OpenEXR writers, all written to a temporary file and renamed;
//! - [`model_file`]: the safetensors model file, loaded through a memory map and validated before use;
//! - [`srgb`]: the sRGB transfer functions and their tables; [`colour`]: colour spaces (CIE XYZ to linear sRGB);
//! - [`btf`]: Bonn's binary BTF containers (UBO2014 DFMF, FMF), decoded block by block for a streaming fit.
//!
//! ```
//! use tt_io::{dataset, write};
//! // A 3 × 3 grid of (light, view) images with UTIA-style names, loaded into the data tensor.
//! let dir = std::env::temp_dir().join(format!("tt-io-doc-{}", std::process::id()));
//! std::fs::create_dir_all(&dir).unwrap();
//! let angles = [(0, 0), (30, 0), (30, 120)];
//! for (il, &(tl, pl)) in angles.iter().enumerate() {
//!     for (iv, &(tv, pv)) in angles.iter().enumerate() {
//!         let name = format!("tl{tl:03}_pl{pl:03}_tv{tv:03}_pv{pv:03}.png");
//!         let value = (il * 3 + iv) as f32 / 8.0;
//!         write::write_image(&dir.join(name), 2, 2, 1, &[value; 4], write::ImageFileFormat::Png8).unwrap();
//!     }
//! }
//! let ds = dataset::load(&dir, &dataset::LoadOptions::default()).unwrap();
//! assert_eq!(ds.tensor.factor_dims(), &[3, 3]); // [lights, views]
//! assert_eq!(ds.tensor.get(0, &[2, 1]), (255.0f32 * 7.0 / 8.0).round() / 255.0);
//! std::fs::remove_dir_all(&dir).unwrap();
//! ```
#![deny(missing_docs)]
// Not `forbid`: the model file's memory map (memmap2's `Mmap::map`) and the byte views of the basis need
// `unsafe`; each of those four functions allows it and says why.
#![deny(unsafe_code)]

pub mod btf;
pub mod budget;
pub mod colour;
pub mod dataset;
pub mod fit_plan;
pub mod model_file;
pub mod srgb;
pub mod write;

mod exr_fast;
