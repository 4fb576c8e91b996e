//! The server without a browser: it answers only on 127.0.0.1, serves only the page and its model, and reduces a
//! model that exceeds the browser's limits with HOOI to the largest ranks that fit.

mod common;

use std::io::{Read, Write};
use std::net::TcpStream;

use common::{synth_model, synth_pca};
use tt_core::Direction;
use tt_render::{Interp, Renderer};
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
    let (st, c) = get(server.url(), &format!("/coeffs?{q}&view=30,45&light=60,200"));
    assert_eq!(st, 200);
    let c: serde_json::Value = serde_json::from_slice(&c).unwrap();
    assert_eq!(c["modes"][0].as_array().unwrap().len(), ranks[0]);
    assert_eq!(c["modes"][1].as_array().unwrap().len(), ranks[1]);
    assert_eq!(get(server.url(), &format!("/coeffs?{q}&view=30&light=60,200")).0, 400);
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
    // The interpolants are those `tt render` resolves for this PCA model.
    let r = Renderer::new(&pca, Interp::default()).unwrap();
    let (iv, il) = r.resolve(Interp::default());
    assert_eq!(meta["interps"], serde_json::json!([il.name(), iv.name()]));
    assert_eq!(get(server.url(), "/basis.bin?ranks=21,37").1.len(), 64 * 3 * (21 * 37usize).div_ceil(4) * 8);
    // /coeffs: the joint vector c is the Renderer's blend.
    for (v, l) in [((30.0, 45.0), (60.0, 200.0)), ((0.0, 0.0), (80.0, 123.0))] {
        let q = format!("/coeffs?ranks=21,37&view={},{}&light={},{}", v.0, v.1, l.0, l.1);
        let (st, body) = get(server.url(), &q);
        assert_eq!(st, 200);
        let c: serde_json::Value = serde_json::from_slice(&body).unwrap();
        assert_eq!(c["modes"][0].as_array().unwrap().len(), 21);
        assert_eq!(c["modes"][1].as_array().unwrap().len(), 37);
        let joint: Vec<f64> = c["joint"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
        let view = Direction::from_degrees(v.0, v.1).unwrap();
        let light = Direction::from_degrees(l.0, l.1).unwrap();
        let (want, _) = r.coefficients(view, light, Interp::default());
        assert_eq!(joint.len(), want.len());
        let m = want.iter().fold(0.0f64, |m, &x| m.max(f64::from(x).abs()));
        for (k, (&a, &b)) in joint.iter().zip(&want).enumerate() {
            assert!((a - f64::from(b)).abs() <= 1e-5 * m, "{q}: c[{k}] = {a} vs the Renderer's {b}");
        }
    }
    // A TensorTextures model has no joint vector.
    let tt = serve(synth_model(8), &ViewOptions::default()).unwrap();
    let (_, body) = get(tt.url(), "/model.json?layers=2048&size=16384");
    let meta: serde_json::Value = serde_json::from_slice(&body).unwrap();
    assert_eq!(meta["kind"], "tensortextures");
    let (_, body) = get(tt.url(), "/coeffs?ranks=21,37&view=30,45&light=60,200");
    let c: serde_json::Value = serde_json::from_slice(&body).unwrap();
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
