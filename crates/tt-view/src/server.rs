//! The HTTP side: 127.0.0.1 only, the embedded page and the model it was started with, nothing else.
//!
//! Routes (GET; anything else is 404):
//! - `/`, `/index.html`, `/viewer.js`: the embedded page;
//! - `/model.json?layers=L&size=S`: metadata for a browser whose `MAX_ARRAY_TEXTURE_LAYERS` is L and
//!   `MAX_TEXTURE_SIZE` is S; the model is reduced (HOOI) to the largest ranks that fit when needed;
//! - `/basis.bin?ranks=a,b`, `/grid.bin?ranks=a,b`: the basis and direction grids of a model announced by
//!   `/model.json`, in the layout of [`crate::layout`];
//! - `/coeffs?ranks=a,b&view=θ,φ&light=θ,φ`: the representation vectors of both modes at a (view, light) pair in
//!   degrees, with the default interpolant (the plane's per-frame coefficients), as `modes`; for a PCA model also
//!   its joint coefficient vector c (`joint`, [`crate::pca`]), `null` otherwise.
//!
//! A PCA model is served in its two-mode form ([`crate::pca`]): `/model.json` says `"kind": "pca"` and gives
//! `pca.rank` (K), `pca.core_ranks` (the exact form's ranks), its relative error and that of any reduction.

use std::io::Cursor;
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;

use serde_json::json;
use tiny_http::{Header, Request, Response};
use tt_core::{Direction, TensorTexture};
use tt_render::{Interp, Renderer};

use crate::error::{Result, ViewError};
use crate::layout::{basis_bytes, basis_layers, fit_ranks_from, view_ranks, Limits, Prepared, GRID_SIZE};
use crate::ViewOptions;

const INDEX_HTML: &str = include_str!("../web/index.html");
const VIEWER_JS: &str = include_str!("../web/viewer.js");

/// A running viewer. Dropping it (or [`Server::stop`]) stops serving and joins the server thread.
pub struct Server {
    url: String,
    http: Arc<tiny_http::Server>,
    thread: Option<JoinHandle<()>>,
}

impl std::fmt::Debug for Server {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Server").field("url", &self.url).finish()
    }
}

impl Server {
    /// The page's address, `http://127.0.0.1:PORT/`.
    pub fn url(&self) -> &str {
        &self.url
    }

    /// Stops serving and waits for the server thread.
    pub fn stop(mut self) {
        self.shutdown();
    }

    /// Serves until the process is stopped (the CLI's foreground mode).
    pub fn wait(mut self) {
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }

    fn shutdown(&mut self) {
        self.http.unblock();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        self.shutdown();
    }
}

struct State {
    /// The model the viewer was started with.
    source: Arc<TensorTexture>,
    /// The ranks it is viewed at before any reduction ([`crate::layout::view_ranks`]).
    full: Vec<usize>,
    /// The prepared models, by viewed ranks.
    prepared: Mutex<Vec<Arc<Prepared>>>,
    max_bytes: usize,
}

/// Checks that `model` can be viewed, binds 127.0.0.1 (`opts.port`, or a free port) and serves the viewer on a
/// background thread until the returned [`Server`] is stopped or dropped.
pub fn serve(model: TensorTexture, opts: &ViewOptions) -> Result<Server> {
    let source = Arc::new(model);
    let full = view_ranks(&source)?;
    let mut prepared = Vec::new();
    if source.is_pca() {
        // Checks its modes and hemispheres now; its two-mode form is made for the ranks the browser can take.
        Renderer::new(&source, Interp::default()).map_err(|e| ViewError::Model { detail: e.to_string() })?;
    } else {
        prepared.push(Arc::new(Prepared::new(Arc::clone(&source), &full)?));
    }
    let addr = format!("127.0.0.1:{}", opts.port.unwrap_or(0));
    let http =
        tiny_http::Server::http(&addr).map_err(|e| ViewError::Bind { addr: addr.clone(), detail: e.to_string() })?;
    let port = http
        .server_addr()
        .to_ip()
        .map(|a| a.port())
        .ok_or_else(|| ViewError::Bind { addr: addr.clone(), detail: "not an IP socket".into() })?;
    let http = Arc::new(http);
    let state = State { source, full, prepared: Mutex::new(prepared), max_bytes: opts.max_basis_bytes };
    let h = Arc::clone(&http);
    let thread = std::thread::Builder::new()
        .name("tt-view".into())
        .spawn(move || {
            for req in h.incoming_requests() {
                handle(&state, req);
            }
        })
        .map_err(|e| ViewError::Bind { addr: addr.clone(), detail: format!("cannot start the server thread: {e}") })?;
    Ok(Server { url: format!("http://127.0.0.1:{port}/"), http, thread: Some(thread) })
}

type Reply = Response<Cursor<Vec<u8>>>;

fn header(k: &str, v: &str) -> Header {
    // Both are ASCII literals of this file.
    Header::from_bytes(k.as_bytes(), v.as_bytes()).unwrap_or_else(|_| Header::from_bytes("X-Invalid", "1").unwrap())
}

fn reply(status: u16, mime: &str, body: Vec<u8>) -> Reply {
    Response::from_data(body)
        .with_status_code(status)
        .with_header(header("Content-Type", mime))
        .with_header(header("Cache-Control", "no-store"))
}

fn text(status: u16, msg: &str) -> Reply {
    reply(status, "text/plain; charset=utf-8", msg.as_bytes().to_vec())
}

fn handle(state: &State, req: Request) {
    let url = req.url().to_string();
    let resp = if *req.method() != tiny_http::Method::Get {
        text(404, "not found")
    } else {
        route(state, &url).unwrap_or_else(|e| match e {
            ViewError::Request { .. } => text(400, &e.to_string()),
            ViewError::TooLarge { .. } | ViewError::Model { .. } => text(422, &e.to_string()),
            _ => text(500, &e.to_string()),
        })
    };
    // A client that went away is not the server's problem.
    let _ = req.respond(resp);
}

fn route(state: &State, url: &str) -> Result<Reply> {
    let (path, query) = url.split_once('?').unwrap_or((url, ""));
    let q = Query::parse(query);
    Ok(match path {
        "/" | "/index.html" => reply(200, "text/html; charset=utf-8", INDEX_HTML.as_bytes().to_vec()),
        "/viewer.js" => reply(200, "text/javascript; charset=utf-8", VIEWER_JS.as_bytes().to_vec()),
        "/model.json" => {
            let limits =
                Limits { max_layers: q.usize("layers")?, max_size: q.usize("size")?, max_bytes: state.max_bytes };
            let p = prepared_for(state, &limits)?;
            reply(200, "application/json", metadata(&p).to_string().into_bytes())
        }
        "/basis.bin" | "/grid.bin" | "/coeffs" => {
            let ranks = q.list("ranks")?;
            let Some(p) = find_prepared(state, &ranks) else {
                return Ok(text(404, "no model with these ranks (ask /model.json first)"));
            };
            match path {
                "/basis.bin" => reply(200, "application/octet-stream", p.basis_f16()),
                "/grid.bin" => reply(200, "application/octet-stream", p.grids_f16()),
                _ => {
                    let view = q.direction("view")?;
                    let light = q.direction("light")?;
                    let modes: Vec<Vec<f32>> =
                        (0..2).map(|m| p.coefficients(m, if m == p.illum { light } else { view })).collect();
                    let joint = p.joint_coefficients(view, light);
                    reply(200, "application/json", json!({ "modes": modes, "joint": joint }).to_string().into_bytes())
                }
            }
        }
        _ => text(404, "not found"),
    })
}

fn find_prepared(state: &State, ranks: &[usize]) -> Option<Arc<Prepared>> {
    let cache = state.prepared.lock().ok()?;
    cache.iter().find(|p| p.model.basis.ranks() == ranks).cloned()
}

fn prepared_for(state: &State, limits: &Limits) -> Result<Arc<Prepared>> {
    let ranks = fit_ranks_from(state.source.format, &state.full, limits)?;
    if let Some(p) = find_prepared(state, &ranks) {
        return Ok(p);
    }
    let p = Arc::new(Prepared::new(Arc::clone(&state.source), &ranks)?);
    if let Ok(mut cache) = state.prepared.lock() {
        cache.push(Arc::clone(&p));
    }
    Ok(p)
}

fn metadata(p: &Prepared) -> serde_json::Value {
    let m = &p.model;
    let f = m.format;
    let per = m.basis.per_texel();
    let modes: Vec<serde_json::Value> = m
        .modes
        .iter()
        .map(|mode| {
            let dirs: Vec<[f64; 2]> = mode.directions.iter().map(|d| [d.theta_deg(), d.phi_deg()]).collect();
            json!({ "name": mode.name, "rank": mode.rank(), "samples": mode.samples(), "directions": dirs })
        })
        .collect();
    let pca = p.pca.as_ref().map(|v| {
        json!({
            "rank": v.factors.rank,
            "core_ranks": v.factors.full_ranks,
            "rel_error": v.rel_error,
            "reduction_rel_error": v.factors.rel_error(),
        })
    });
    json!({
        "kind": if pca.is_some() { "pca" } else { "tensortextures" },
        "pca": pca,
        "width": f.width,
        "height": f.height,
        "channels": f.channels,
        "encoding": f.encoding.name(),
        "linearized": f.linearized,
        "ranks": m.basis.ranks(),
        "reduced_from": p.reduced_from,
        "rel_error": m.stats.rel_error(),
        "illum": p.illum,
        "view": p.view,
        "modes": modes,
        "interps": p.interps().iter().map(|i| i.name()).collect::<Vec<_>>(),
        "layers": basis_layers(f.channels, per),
        "groups": per.div_ceil(4),
        "basis_bytes": basis_bytes(f.width * f.height, f.channels, per),
        "grid_size": GRID_SIZE,
    })
}

struct Query<'a>(Vec<(&'a str, String)>);

impl<'a> Query<'a> {
    fn parse(q: &'a str) -> Self {
        Self(
            q.split('&')
                .filter_map(|kv| kv.split_once('='))
                .map(|(k, v)| (k, v.replace("%2C", ",").replace("%2c", ",")))
                .collect(),
        )
    }

    fn get(&self, name: &'static str) -> Result<&str> {
        self.0
            .iter()
            .find(|(k, _)| *k == name)
            .map(|(_, v)| v.as_str())
            .ok_or(ViewError::Request { name, detail: "missing".into() })
    }

    fn usize(&self, name: &'static str) -> Result<usize> {
        let v = self.get(name)?;
        v.parse().map_err(|_| ViewError::Request { name, detail: format!("{v:?} is not a whole number") })
    }

    fn list(&self, name: &'static str) -> Result<Vec<usize>> {
        let v = self.get(name)?;
        v.split(',')
            .map(|x| x.parse().map_err(|_| ViewError::Request { name, detail: format!("{v:?} is not a,b") }))
            .collect()
    }

    fn direction(&self, name: &'static str) -> Result<Direction> {
        let v = self.get(name)?;
        let bad = || ViewError::Request { name, detail: format!("{v:?} is not θ,φ in degrees") };
        let (t, p) = v.split_once(',').ok_or_else(bad)?;
        let (t, p): (f64, f64) = (t.parse().map_err(|_| bad())?, p.parse().map_err(|_| bad())?);
        if !t.is_finite() || !p.is_finite() {
            return Err(bad());
        }
        // The hemisphere lookup clamps θ to just below 90°.
        Ok(Direction::new_unchecked(t.to_radians(), p.to_radians()))
    }
}
