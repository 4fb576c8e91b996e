//! The server without a browser: it answers only on 127.0.0.1, serves only the page and its model, reduces a
//! model that exceeds the browser's limits with HOOI to the largest ranks that fit, and serves the weights of the
//! interpolant `tt render` resolves on the model: per-mode vectors and grids when it is separable, W and tables of
//! W when it is joint.

mod common;

use std::io::{Read, Write};
use std::net::TcpStream;

use common::{synth_model, synth_pca};
use serde_json::Value;
use tt_core::Direction;
use tt_render::{Interp, Renderer, Resolved};
use tt_view::layout::{basis_layers, fit_ranks, Limits};
use tt_view::{serve, ViewOptions};

/// GET `path` from `url`'s server: (status, body).
fn get(url: &str, path: &str) -> (u16, Vec<u8>) {
    let host = url.trim_start_matches("http://").trim_end_matches('/');
    let mut s = TcpStream::connect(host).unwrap();
    write!(s, "GET {path} HTTP/1.0\r\nHost: {host}\r\nConnection: close\r\n\r\n").unwrap();
    let mut buf = Vec::new();
    s.read_to_end(&mut buf).unwrap();
    let split = buf.windows(4).position(|w| w == b"\r\n\r\n").unwrap();
    let head = String::from_utf8_lossy(&buf[..split]).into_owned();
    let status = head.split_whitespace().nth(1).unwrap().parse().unwrap();
    (status, buf[split + 4..].to_vec())
}

/// GET a JSON reply, asserting status 200.
fn get_json(url: &str, path: &str) -> Value {
    let (st, body) = get(url, path);
    assert_eq!(st, 200, "{path}: {}", String::from_utf8_lossy(&body));
    serde_json::from_slice(&body).unwrap()
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect()
}

/// Asserts `a` equals `b` to `tol` of b's largest magnitude.
fn assert_close(a: &[f64], b: &[f64], tol: f64, what: &str) {
    assert_eq!(a.len(), b.len(), "{what}");
    let m = b.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    for (k, (x, y)) in a.iter().zip(b).enumerate() {
        assert!((x - y).abs() <= tol * m, "{what}[{k}]: {x} vs {y} (max {m})");
    }
}

#[test]
fn serves_the_page_and_the_model_only() {
    let model = synth_model(8);
    let server = serve(model.clone(), &ViewOptions::default()).unwrap();
    assert!(server.url().starts_with("http://127.0.0.1:"));
    let (st, body) = get(server.url(), "/");
    assert_eq!(st, 200);
    assert!(String::from_utf8_lossy(&body).contains("viewer.js"));
    assert_eq!(get(server.url(), "/viewer.js").0, 200);
    for bad in ["/etc/passwd", "/../Cargo.toml", "/index.htm", "/basis.bin?ranks=1,1", "/src/lib.rs"] {
        assert_eq!(get(server.url(), bad).0, 404, "{bad}");
    }
    assert_eq!(get(server.url(), "/model.json").0, 400, "missing limits");
    let (st, body) = get(server.url(), "/model.json?layers=2048&size=16384");
    assert_eq!(st, 200);
    let meta: serde_json::Value = serde_json::from_slice(&body).unwrap();
    assert_eq!(meta["ranks"], serde_json::json!([21, 37]));
    assert!(meta["reduced_from"].is_null());
    // The basis texture: C·⌈P/4⌉ layers of 8 × 8 RGBA halves, layer c·G + g holding T[t, 4g..4g+4], channel c.
    let (st, basis) = get(server.url(), "/basis.bin?ranks=21,37");
    assert_eq!(st, 200);
    let p: usize = 21 * 37;
    let g = p.div_ceil(4);
    assert_eq!(basis.len(), 8 * 8 * 3 * g * 8);
    let values = model.basis.to_f32_vec();
    for (pix, ch, k) in [(0, 0, 0), (5, 2, 13), (63, 1, p - 1)] {
        let t = pix * 3 + ch;
        let at = 2 * ((ch * g + k / 4) * 64 * 4 + pix * 4 + k % 4);
        let h = half::f16::from_le_bytes([basis[at], basis[at + 1]]).to_f32();
        let x = values[t * p + k];
        assert!((h - x).abs() <= 1e-3 * x.abs().max(1e-3), "texel {t} coefficient {k}: {h} vs {x}");
    }
    server.stop();
}

#[test]
fn a_model_over_the_limits_is_reduced_to_the_largest_ranks_that_fit() {
    let model = synth_model(8);
    let limits = Limits { max_layers: 60, max_size: 4096, max_bytes: 1 << 30 };
    let ranks = fit_ranks(&model, &limits).unwrap();
    let p: usize = ranks.iter().product();
    assert!(basis_layers(3, p) <= 60, "{ranks:?}");
    // No pair of ranks with a larger product fits: 3·⌈P/4⌉ ≤ 60 means P ≤ 80.
    assert_eq!(p, 80, "{ranks:?}");
    let too_small = Limits { max_layers: 60, max_size: 4, max_bytes: 1 << 30 };
    assert!(fit_ranks(&model, &too_small).unwrap_err().to_string().contains("8×8"));

    let server = serve(model, &ViewOptions::default()).unwrap();
    let (st, body) = get(server.url(), "/model.json?layers=60&size=4096");
    assert_eq!(st, 200);
    let meta: serde_json::Value = serde_json::from_slice(&body).unwrap();
    assert_eq!(meta["reduced_from"], serde_json::json!([21, 37]));
    assert_eq!(meta["ranks"], serde_json::json!(ranks));
    assert!(meta["layers"].as_u64().unwrap() <= 60);
    let q = format!("ranks={},{}", ranks[0], ranks[1]);
    assert_eq!(get(server.url(), &format!("/basis.bin?{q}")).1.len(), 64 * 60 * 8);
    // The default resolves joint on this model: W over the reduced ranks, no per-mode vectors.
    assert_eq!(meta["interp_joint"], true);
    let c = get_json(server.url(), &format!("/coeffs?{q}&view=30,45&light=60,200"));
    assert!(c["modes"].is_null());
    assert_eq!(c["weights"].as_array().unwrap().len(), p);
    assert_eq!(get(server.url(), &format!("/coeffs?{q}&view=30&light=60,200")).0, 400);
    server.stop();

    // A separable interpolant has per-mode vectors at the reduced ranks, and W = l ⊗ v.
    let opts = ViewOptions { interp: Interp::NaturalNeighbor, ..ViewOptions::default() };
    let server = serve(synth_model(8), &opts).unwrap();
    let meta = get_json(server.url(), "/model.json?layers=60&size=4096");
    assert_eq!(meta["ranks"], serde_json::json!(ranks));
    assert_eq!(meta["interp_joint"], false);
    let c = get_json(server.url(), &format!("/coeffs?{q}&view=30,45&light=60,200"));
    let (a, b) = (floats(&c["modes"][0]), floats(&c["modes"][1]));
    assert_eq!((a.len(), b.len()), (ranks[0], ranks[1]));
    let kron: Vec<f64> = a.iter().flat_map(|x| b.iter().map(move |y| x * y)).collect();
    assert_close(&floats(&c["weights"]), &kron, 1e-6, "W = l ⊗ v");
    server.stop();
}

#[test]
fn a_pca_model_is_served_in_its_two_mode_form() {
    let pca = synth_pca(8, 40);
    let server = serve(pca.clone(), &ViewOptions::default()).unwrap();
    let (st, body) = get(server.url(), "/model.json?layers=2048&size=16384");
    assert_eq!(st, 200, "{}", String::from_utf8_lossy(&body));
    let meta: serde_json::Value = serde_json::from_slice(&body).unwrap();
    assert_eq!(meta["kind"], "pca");
    assert_eq!(meta["pca"]["rank"], 40);
    assert_eq!(meta["pca"]["core_ranks"], serde_json::json!([21, 37]));
    assert_eq!(meta["ranks"], serde_json::json!([21, 37]));
    assert!(meta["reduced_from"].is_null());
    assert_eq!(meta["modes"][0]["name"], "illum");
    assert_eq!(meta["modes"][1]["name"], "view");
    // The interpolant is the one `tt render` resolves for this PCA model: joint, so no grids.
    let r = Renderer::new(&pca, Interp::default()).unwrap();
    let resolved = r.resolve(Interp::default());
    assert!(matches!(resolved, Resolved::Joint(_)), "{resolved}");
    assert_eq!(meta["interp"], resolved.to_string());
    assert_eq!(meta["interp_joint"], true);
    assert!(meta["interps"].is_null());
    assert_eq!(meta["table"]["sphere"], serde_json::json!(tt_view::table::SPHERE_TABLE));
    assert_eq!(meta["table"]["cylinder"], serde_json::json!([tt_view::table::CYLINDER_TABLE, 1]));
    assert_eq!(get(server.url(), "/grid.bin?ranks=21,37").0, 404);
    assert_eq!(get(server.url(), "/basis.bin?ranks=21,37").1.len(), 64 * 3 * (21 * 37usize).div_ceil(4) * 8);
    // /coeffs: the joint vector c is the Renderer's blend, from W of the two-mode form.
    for (v, l) in [((30.0, 45.0), (60.0, 200.0)), ((0.0, 0.0), (80.0, 123.0))] {
        let q = format!("/coeffs?ranks=21,37&view={},{}&light={},{}", v.0, v.1, l.0, l.1);
        let c = get_json(server.url(), &q);
        assert!(c["modes"].is_null());
        assert_eq!(c["weights"].as_array().unwrap().len(), 21 * 37);
        let view = Direction::from_degrees(v.0, v.1).unwrap();
        let light = Direction::from_degrees(l.0, l.1).unwrap();
        let (want, _) = r.coefficients(view, light, Interp::default());
        let want: Vec<f64> = want.into_iter().map(f64::from).collect();
        assert_close(&floats(&c["joint"]), &want, 1e-5, &q);
    }
    // A TensorTextures model has no joint vector.
    let tt = serve(synth_model(8), &ViewOptions::default()).unwrap();
    let meta = get_json(tt.url(), "/model.json?layers=2048&size=16384");
    assert_eq!(meta["kind"], "tensortextures");
    let c = get_json(tt.url(), "/coeffs?ranks=21,37&view=30,45&light=60,200");
    assert!(c["joint"].is_null());
    tt.stop();

    // Over the limits: the coefficients are reduced with HOOI to the largest ranks that fit, and the page is told
    // how much that costs.
    let (st, body) = get(server.url(), "/model.json?layers=60&size=4096");
    assert_eq!(st, 200);
    let meta: serde_json::Value = serde_json::from_slice(&body).unwrap();
    assert_eq!(meta["reduced_from"], serde_json::json!([21, 37]));
    let ranks: Vec<usize> = meta["ranks"].as_array().unwrap().iter().map(|x| x.as_u64().unwrap() as usize).collect();
    assert_eq!(ranks.iter().product::<usize>(), 80, "{ranks:?}");
    let e = meta["pca"]["reduction_rel_error"].as_f64().unwrap();
    assert!(e > 0.0 && e < 0.5, "{e}");
    assert!(meta["rel_error"].as_f64().unwrap() >= meta["pca"]["rel_error"].as_f64().unwrap());
    let q = format!("ranks={},{}", ranks[0], ranks[1]);
    assert_eq!(get(server.url(), &format!("/basis.bin?{q}")).1.len(), 64 * 60 * 8);
    server.stop();
}

#[test]
fn the_default_interpolant_is_the_one_tt_render_resolves() {
    let model = synth_model(8);
    let r = Renderer::new(&model, Interp::default()).unwrap();
    let resolved = r.resolve(Interp::default());
    // On the synthetic coins the cross-validation picks the joint interpolant (the path under test here).
    assert!(matches!(resolved, Resolved::Joint(_)), "{resolved}");
    let server = serve(model.clone(), &ViewOptions::default()).unwrap();
    let meta = get_json(server.url(), "/model.json?layers=2048&size=16384");
    assert_eq!(meta["interp"], resolved.to_string());
    assert_eq!(meta["interp_joint"], true);
    assert_eq!(get(server.url(), "/grid.bin?ranks=21,37").0, 404);
    // The plane's W is the Renderer's, in the model's order.
    for (v, l) in [((30.0, 45.0), (60.0, 200.0)), ((0.0, 0.0), (80.0, 123.0)), ((30.0, 0.0), (60.0, 30.0))] {
        let q = format!("/coeffs?ranks=21,37&view={},{}&light={},{}", v.0, v.1, l.0, l.1);
        let c = get_json(server.url(), &q);
        assert!(c["modes"].is_null() && c["joint"].is_null());
        let view = Direction::from_degrees(v.0, v.1).unwrap();
        let light = Direction::from_degrees(l.0, l.1).unwrap();
        let want: Vec<f64> = r.contraction_weights(view, light, Interp::default()).into_iter().map(f64::from).collect();
        assert_close(&floats(&c["weights"]), &want, 1e-6, &q);
    }
    // The tables: spans of computed entries, then their half floats layer by layer (tt_view::table).
    let groups = (21 * 37usize).div_ceil(4);
    for surface in ["sphere", "cylinder"] {
        let (st, body) =
            get(server.url(), &format!("/table.bin?ranks=21,37&surface={surface}&view=20,100&light=45,30"));
        assert_eq!(st, 200, "{}", String::from_utf8_lossy(&body));
        let word = |k: usize| u32::from_le_bytes(body[4 * k..4 * k + 4].try_into().unwrap()) as usize;
        let spans = word(0);
        let size = &meta["table"][surface];
        let (nu, nv) = (size[0].as_u64().unwrap() as usize, size[1].as_u64().unwrap() as usize);
        let mut texels = 0;
        for s in 0..spans {
            let (j, i0, len) = (word(1 + 3 * s), word(2 + 3 * s), word(3 + 3 * s));
            assert!(j < nv && len > 0 && i0 + len <= nu, "{surface}: span {s} = {j}, {i0}, {len}");
            texels += len;
        }
        assert!(texels > 0 && texels < nu * nv, "{surface}: {texels} of {nu}×{nv} entries");
        assert_eq!(body.len(), 4 + 12 * spans + texels * groups * 8, "{surface}");
    }
    for bad in ["surface=plane&view=20,100&light=45,30", "surface=cone&view=20,100&light=45,30", "surface=sphere"] {
        assert_eq!(get(server.url(), &format!("/table.bin?ranks=21,37&{bad}")).0, 400, "{bad}");
    }
    server.stop();

    // A separable interpolant keeps the per-mode grids and has no tables.
    let opts = ViewOptions { interp: Interp::ThinPlate, ..ViewOptions::default() };
    let server = serve(model, &opts).unwrap();
    let meta = get_json(server.url(), "/model.json?layers=2048&size=16384");
    assert_eq!(meta["interp"], "tps");
    assert_eq!(meta["interp_joint"], false);
    assert_eq!(meta["interps"], serde_json::json!(["tps", "tps"]));
    assert!(meta["table"].is_null());
    let (st, grids) = get(server.url(), "/grid.bin?ranks=21,37");
    assert_eq!(st, 200);
    let n = tt_view::layout::GRID_SIZE;
    assert_eq!(grids.len(), (21usize.div_ceil(4) + 37usize.div_ceil(4)) * n * n * 8);
    assert_eq!(get(server.url(), "/table.bin?ranks=21,37&surface=sphere&view=20,100&light=45,30").0, 404);
    server.stop();
}
