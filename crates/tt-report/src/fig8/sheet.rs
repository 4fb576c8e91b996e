//! The report's pictures: the sheet's sample (input | PCA | TensorTextures and the ꟻLIP maps of the last two)
//! and the singular spectra.

use std::path::Path;

use tt_core::contract::{contract_weights, kron};
use tt_core::pca::Pca;
use tt_core::TensorTexture;
use tt_io::write::{write_image, ImageFileFormat};

use super::design::mode_indices;
use crate::error::Result;
use crate::metrics::{flip_map, magma, Rgb8};
use crate::plot::{side_by_side, spectra_plot};
use crate::stored::to_stored;

/// The sample of the sheet: three renderings of one image and the ꟻLIP maps of the two methods.
#[derive(Debug, Clone)]
pub struct Sample {
    /// The input model's image, PCA's, and the compressed model's, in the input's stored encoding.
    pub images: [Vec<f32>; 3],
    /// ꟻLIP error maps (one value per pixel) of PCA's image and the compressed model's against the input's.
    pub flip_maps: [Vec<f32>; 2],
    /// PCA's eigentextures: as many as the compressed model's basis vectors (at most the image count).
    pub eigentextures: usize,
    /// The sample's row in the illumination mode (the middle light).
    pub light: usize,
    /// Its row in the view mode (the first view).
    pub view: usize,
}

/// The sheet's sample (middle light, first view): the input model's image, PCA's with as many eigentextures as
/// `compressed` has basis vectors, and `compressed`'s, with the ꟻLIP maps of the last two against the first.
/// `pca` is the PCA of `input`'s images.
pub fn sample_images(input: &TensorTexture, compressed: &TensorTexture, pca: &Pca) -> Result<Sample> {
    let (il, _) = mode_indices(input);
    let li = input.modes[il].samples() / 2;
    let idx = if il == 0 { [li, 0] } else { [0, li] };
    let u_in: Vec<_> = input.modes.iter().map(|m| m.u.clone()).collect();
    let u_c: Vec<_> = compressed.modes.iter().map(|m| m.u.clone()).collect();
    let orig = tt_core::basis::reconstruct(&input.basis, &u_in, &idx)?;
    let tt = tt_core::basis::reconstruct(&compressed.basis, &u_c, &idx)?;
    // PCA's coefficients of the sample: its row of the Kronecker product of the mode matrices.
    let rows_f32: Vec<Vec<f32>> = input.modes.iter().zip(idx).map(|(m, i)| m.row_f32(i)).collect();
    let x = kron(&rows_f32.iter().map(|r| r.as_slice()).collect::<Vec<_>>());
    let k = compressed.basis.per_texel().min(pca.eigenvalues.len());
    let w = pca.weights(&x, k)?;
    let mut pca_img = vec![0f32; input.basis.texels()];
    contract_weights(&input.basis, &w, &mut pca_img)?;
    let mut imgs = [orig, pca_img, tt];
    for im in imgs.iter_mut() {
        to_stored(input, im);
    }
    let shown: Vec<Rgb8> = imgs.iter().map(|im| Rgb8::from_stored(im, &input.format)).collect();
    let map = |t: &Rgb8| flip_map(&shown[0], t).unwrap_or_default();
    let flip_maps = [map(&shown[1]), map(&shown[2])];
    Ok(Sample { images: imgs, flip_maps, eigentextures: k, light: li, view: 0 })
}

/// Writes `sheet.png` (the sample's three images, then the two ꟻLIP maps in magma, side by side) and `spectra.png`
/// (the singular spectra of the view and illumination modes) into `dir`.
pub(super) fn write_pictures(dir: &Path, input: &TensorTexture, sample: &Sample) -> Result<()> {
    let (il, vw) = mode_indices(input);
    let f = input.format;
    let rgb = |im: &[f32]| Rgb8::from_stored(im, &f).data.iter().map(|&v| f32::from(v) / 255.0).collect::<Vec<_>>();
    let panels = [
        rgb(&sample.images[0]),
        rgb(&sample.images[1]),
        rgb(&sample.images[2]),
        magma(&sample.flip_maps[0]),
        magma(&sample.flip_maps[1]),
    ];
    let (sheet, sw, sh) = side_by_side(&panels, f.width, f.height, 3, 8);
    write_image(&dir.join("sheet.png"), sw, sh, 3, &sheet, ImageFileFormat::Png8)?;
    let plot = spectra_plot(&input.modes[vw].sigma, &input.modes[il].sigma, 480, 320);
    write_image(&dir.join("spectra.png"), 480, 320, 3, &plot, ImageFileFormat::Png8)?;
    Ok(())
}
