//! Rendered values in a model's stored encoding: a fit in linear light (`--linearize`) renders linear values, which
//! go back to the sRGB encoding of its images before they are written or compared with them.

use tt_core::TensorTexture;
use tt_io::write::srgb_encode;

/// Rendered values in the model's stored encoding: re-encoded to sRGB when the fit was linearised.
pub fn to_stored(model: &TensorTexture, values: &mut [f32]) {
    if model.format.linearized {
        for v in values.iter_mut() {
            *v = srgb_encode(*v);
        }
    }
}

/// As [`to_stored`], for interleaved pixels of `channels` values whose last one is alpha when `alpha` is set:
/// colour is re-encoded, alpha is not.
pub fn to_stored_pixels(model: &TensorTexture, values: &mut [f32], channels: usize, alpha: bool) {
    if !model.format.linearized || channels == 0 {
        return;
    }
    let colour = if alpha { channels - 1 } else { channels };
    for px in values.chunks_mut(channels) {
        for v in &mut px[..colour] {
            *v = srgb_encode(*v);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tt_core::{FactorMode, FitStats, ImageFormat, ValueEncoding};

    fn model(linearized: bool) -> TensorTexture {
        let format = ImageFormat { width: 1, height: 1, channels: 2, encoding: ValueEncoding::Unorm8, linearized };
        let mode = FactorMode {
            name: "illum".into(),
            directions: vec![tt_core::Direction::from_degrees(0.0, 0.0).unwrap()],
            u: nalgebra::DMatrix::from_element(1, 1, 1.0),
            sigma: vec![1.0],
            merges: Vec::new(),
        };
        let basis = tt_core::Basis::from_f32(2, vec![1], vec![0.0; 2]).unwrap();
        TensorTexture { format, modes: vec![mode], basis, stats: FitStats::default() }
    }

    #[test]
    fn linearized_models_get_srgb_colour_and_keep_alpha() {
        let (lin, plain) = (model(true), model(false));
        let mut v = [0.5f32, 0.5, 0.2, 0.2];
        to_stored_pixels(&lin, &mut v, 2, true);
        // sRGB of 0.5 is 0.7354; the alpha values (odd indices) are left alone.
        assert!((v[0] - 0.735_357).abs() < 1e-5 && v[1] == 0.5 && v[3] == 0.2, "{v:?}");
        assert_eq!(v[2], srgb_encode(0.2));
        let mut w = [0.5f32, 0.2];
        to_stored(&lin, &mut w);
        assert_eq!(w, [srgb_encode(0.5), srgb_encode(0.2)]);
        let mut u = [0.5f32, 0.2];
        to_stored(&plain, &mut u);
        to_stored_pixels(&plain, &mut u, 2, false);
        assert_eq!(u, [0.5, 0.2]);
    }
}
