//! End-to-end: modes are keyed by name. A model file storing its modes as `[view, illum]` (which the format and
//! the renderer accept) compresses and renders exactly like the same model stored as `[illum, view]`.

mod common;

use std::path::Path;

use common::{ok, s};

use tt_core::mode::{ILLUM, VIEW};
use tt_core::{Basis, TensorTexture};
use tt_io::model_file::{load_model, save_model};

/// The model with its two factor modes stored the other way round: the modes swapped and the basis transposed
/// from `[t, r_0, r_1]` to `[t, r_1, r_0]` by explicit index arithmetic (independent of tt-core's array views).
fn swap_modes(m: &TensorTexture) -> TensorTexture {
    let (r0, r1) = (m.modes[0].rank(), m.modes[1].rank());
    let old = m.basis.to_f32_vec();
    let mut new = vec![0f32; old.len()];
    for t in 0..m.basis.texels() {
        for a in 0..r0 {
            for b in 0..r1 {
                new[t * r0 * r1 + b * r0 + a] = old[t * r0 * r1 + a * r1 + b];
            }
        }
    }
    let mut out = m.clone();
    out.modes.swap(0, 1);
    out.basis = Basis::from_f32(m.basis.texels(), vec![r1, r0], new).unwrap();
    out.validate().unwrap();
    out
}

#[test]
fn a_model_stored_as_view_illum_compresses_and_renders_like_illum_view() {
    let t = tempfile::tempdir().unwrap();
    let set = t.path().join("set");
    ok(&["synth", "coins", s(&set), "--res", "12"]);
    let iv = t.path().join("illum_view.safetensors");
    ok(&["fit", s(&set), "-o", s(&iv), "-q"]);
    let loaded = load_model(&iv).unwrap();
    let names = |m: &TensorTexture| m.modes.iter().map(|x| x.name.clone()).collect::<Vec<_>>();
    assert_eq!(names(&loaded.model), [ILLUM, VIEW]);
    let vi = t.path().join("view_illum.safetensors");
    save_model(&swap_modes(&loaded.model), &vi, &loaded.meta).unwrap();
    assert_eq!(names(&load_model(&vi).unwrap().model), [VIEW, ILLUM]);

    // Different ranks for the two modes, so a positional mix-up cannot go unseen.
    let (ri, rv) = (5, 9);
    let compress = |from: &Path, to: &Path| {
        let (ri, rv) = (ri.to_string(), rv.to_string());
        ok(&["compress", s(from), "-o", s(to), "--illum-rank", &ri, "--view-rank", &rv, "--tol", "0", "-q"]);
        load_model(to).unwrap().model
    };
    let (civ, cvi) = (t.path().join("c_iv.safetensors"), t.path().join("c_vi.safetensors"));
    let (a, b) = (compress(&iv, &civ), compress(&vi, &cvi));
    for m in [&a, &b] {
        assert_eq!(m.mode(ILLUM).unwrap().rank(), ri, "illumination rank of {:?}", names(m));
        assert_eq!(m.mode(VIEW).unwrap().rank(), rv, "view rank of {:?}", names(m));
    }
    assert_eq!(names(&b), [VIEW, ILLUM], "compress keeps the stored order");
    let rel = |x: f64, y: f64| (x - y).abs() / x.max(y);
    assert!(rel(a.stats.error_sq, b.stats.error_sq) < 1e-4, "errors {} vs {}", a.stats.error_sq, b.stats.error_sq);

    // Renders of the two compressions agree, at the normal and between samples.
    for (k, (view, light)) in [("0,0", "0,0"), ("25,40", "35,200")].into_iter().enumerate() {
        let (pa, pb) = (t.path().join(format!("a{k}.png")), t.path().join(format!("b{k}.png")));
        for (m, p) in [(&civ, &pa), (&cvi, &pb)] {
            ok(&["render", s(m), "--view", view, "--light", light, "-o", s(p), "--bits", "16", "-q"]);
        }
        let read = |p: &Path| image::open(p).unwrap().to_rgb32f().into_raw();
        let (x, y) = (read(&pa), read(&pb));
        assert_eq!(x.len(), y.len());
        let diff = x.iter().zip(&y).map(|(a, b)| (a - b).abs()).fold(0f32, f32::max);
        assert!(diff < 2e-3, "view {view}, light {light}: renders differ by {diff}");
    }
}
