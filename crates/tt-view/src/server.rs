//! The HTTP side: 127.0.0.1 only, the embedded page and the model it was started with, nothing else.
//!
//! Routes (GET; anything else is 404):
//! - `/`, `/index.html`, `/viewer.js`: the embedded page;
//! - `/model.json?layers=L&size=S`: metadata for a browser whose `MAX_ARRAY_TEXTURE_LAYERS` is L and
//!   `MAX_TEXTURE_SIZE` is S; the model is reduced (HOOI) to the largest ranks that fit when needed. It names the
//!   interpolant the page uses (`interp`: what [`crate::ViewOptions::interp`], by default `tt render`'s default,
//!   resolves to on the model, `tt_render::Resolved`'s text; `interp_joint`: whether it is the joint one), the
//!   per-mode interpolants of a separable one (`interps`, else `null`) and, for a joint one, the curved surfaces'
//!   table sizes (`table`: `{"sphere": [N_λ, N_β], "cylinder": [N_λ, 1]}`, else `null`);
//! - `/basis.bin?ranks=a,b`: the basis of a model announced by `/model.json`, in the layout of [`crate::layout`];
//! - `/grid.bin?ranks=a,b`: its per-mode direction grids ([`crate::layout`]), for a separable interpolant only
//!   (404 for a joint one);
//! - `/coeffs?ranks=a,b&view=θ,φ&light=θ,φ`: the plane's per-frame weights at a (view, light) pair in degrees:
//!   `modes`, the representation vectors of both modes for a separable interpolant (`null` for a joint one),
//!   `weights`, eq. (8)'s contraction weights W in the viewed model's mode order (l ⊗ v, or the joint
//!   interpolant's `Σ_ij w_ij Û_illum[i] ⊗ Û_view[j]`), and for a PCA model its joint coefficient vector c
//!   (`joint`, [`crate::pca`]; `null` otherwise);
//! - `/table.bin?ranks=a,b&surface=sphere|cylinder&view=θ,φ&light=θ,φ`: for a joint interpolant, W tabled over the
//!   curved surface for that world view and light ([`crate::table`]), half floats; 404 for a separable one.
//!
//! A PCA model is served in its two-mode form ([`crate::pca`]): `/model.json` says `"kind": "pca"` and gives
//! `pca.rank` (K), `pca.core_ranks` (the exact form's ranks), its relative error and that of any reduction. Its
//! interpolant is resolved on the PCA model itself and carried to the two-mode form, which has the same sampled
//! directions (`tt_render::Renderer::with_resolved`).

use std::io::Cursor;
use std::sync::{Arc, Mutex, OnceLock};
use std::thread::JoinHandle;

use serde_json::json;
use tiny_http::{Header, Request, Response};
use tt_core::{Direction, TensorTexture};
use tt_render::{Renderer, Resolved, Surface};

use crate::error::{Result, ViewError};
use crate::layout::{basis_bytes, basis_layers, fit_ranks_from, resolve, view_ranks, Limits, Prepared, GRID_SIZE};
use crate::table::table_size;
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
    /// What the interpolant stands for, resolved on `source` (and carried to every viewed model).
    resolved: Resolved,
    /// The prepared models, by viewed ranks.
    prepared: Mutex<Vec<Arc<Prepared>>>,
    max_bytes: usize,
}

/// Checks that `model` can be viewed, binds 127.0.0.1 (`opts.port`, or a free port) and serves the viewer on a
/// background thread until the returned [`Server`] is stopped or dropped.
pub fn serve(model: TensorTexture, opts: &ViewOptions) -> Result<Server> {
    let source = Arc::new(model);
    let full = view_ranks(&source)?;
    // Checks the modes and hemispheres, and resolves the interpolant as `tt render` does on this model file.
    let resolved = resolve(&source, opts.interp)?;
    let mut prepared = Vec::new();
    if !source.is_pca() {
        // A PCA model's two-mode form is made for the ranks the browser can take.
        prepared.push(Arc::new(Prepared::with_resolved(Arc::clone(&source), &full, resolved)?));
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
    let state = State { source, full, resolved, prepared: Mutex::new(prepared), max_bytes: opts.max_basis_bytes };
    let h = Arc::clone(&http);
    let thread = std::thread::Builder::new()
        .name("tt-view".into())
        .spawn(move || {
            let (slots, renderers) = Renderers::slots();
            let renderers = Renderers { slots: &slots, renderers: &renderers };
            for req in h.incoming_requests() {
                handle(&state, &renderers, req);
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

/// How many viewed models keep their renderer across requests (one per ranks a browser asked for; more are served
/// with a fresh renderer per request).
const RENDERER_SLOTS: usize = 8;

/// Renderers of the viewed models kept across requests on the server thread, so that the joint interpolant's local
/// fits (`tt_render::PairSpace`), made as queries need them, are made once and not per frame. A renderer borrows
/// its model, so the models sit in append-only slots that live as long as the thread.
struct Renderers<'a> {
    slots: &'a [OnceLock<Arc<Prepared>>],
    renderers: &'a [OnceLock<Renderer<'a>>],
}

impl<'a> Renderers<'a> {
    /// Empty slots for the models and their renderers.
    #[allow(clippy::type_complexity)]
    fn slots() -> (Vec<OnceLock<Arc<Prepared>>>, Vec<OnceLock<Renderer<'a>>>) {
        ((0..RENDERER_SLOTS).map(|_| OnceLock::new()).collect(), (0..RENDERER_SLOTS).map(|_| OnceLock::new()).collect())
    }

    /// `f` with the kept renderer of `p` (made on first use), or with a fresh one when the slots are full.
    fn with<T>(&self, p: &Arc<Prepared>, f: impl FnOnce(&Renderer<'_>) -> Result<T>) -> Result<T> {
        let slot = self.slots.iter().position(|s| s.get().is_none_or(|q| Arc::ptr_eq(q, p)));
        let Some(k) = slot else { return f(&p.renderer()?) };
        let kept = self.slots[k].get_or_init(|| Arc::clone(p));
        if self.renderers[k].get().is_none() {
            // The server thread is the only one here: nothing else sets the slot in between.
            let _ = self.renderers[k].set(kept.renderer()?);
        }
        match self.renderers[k].get() {
            Some(r) => f(r),
            None => f(&p.renderer()?),
        }
    }
}

fn handle(state: &State, renderers: &Renderers<'_>, req: Request) {
    let url = req.url().to_string();
    let resp = if *req.method() != tiny_http::Method::Get {
        text(404, "not found")
    } else {
        route(state, renderers, &url).unwrap_or_else(|e| match e {
            ViewError::Request { .. } => text(400, &e.to_string()),
            ViewError::TooLarge { .. } | ViewError::Model { .. } => text(422, &e.to_string()),
            _ => text(500, &e.to_string()),
        })
    };
    // A client that went away is not the server's problem.
    let _ = req.respond(resp);
}

fn route(state: &State, renderers: &Renderers<'_>, url: &str) -> Result<Reply> {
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
        "/basis.bin" | "/grid.bin" | "/coeffs" | "/table.bin" => {
            let ranks = q.list("ranks")?;
            let Some(p) = find_prepared(state, &ranks) else {
                return Ok(text(404, "no model with these ranks (ask /model.json first)"));
            };
            match path {
                "/basis.bin" => reply(200, "application/octet-stream", p.basis_f16()),
                "/grid.bin" => match p.grids_f16() {
                    Some(g) => reply(200, "application/octet-stream", g),
                    None => text(404, "no per-mode grids: the interpolant is joint (ask /table.bin)"),
                },
                "/table.bin" => {
                    let surface = q.surface()?;
                    if !p.is_joint() {
                        return Ok(text(404, "no table: the interpolant is separable (ask /grid.bin)"));
                    }
                    let (view, light) = (q.direction("view")?, q.direction("light")?);
                    let table = renderers.with(&p, |r| p.table_with(r, surface, view, light))?;
                    reply(200, "application/octet-stream", table.to_spans_f16())
                }
                _ => {
                    let view = q.direction("view")?;
                    let light = q.direction("light")?;
                    let modes: Option<Vec<Vec<f32>>> =
                        (0..2).map(|m| p.coefficients(m, if m == p.illum { light } else { view })).collect();
                    let weights = renderers.with(&p, |r| Ok(r.contraction_weights(view, light, r.interp())))?;
                    let joint = p.joint_coefficients(&weights);
                    let body = json!({ "modes": modes, "weights": weights, "joint": joint });
                    reply(200, "application/json", body.to_string().into_bytes())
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
    let p = Arc::new(Prepared::with_resolved(Arc::clone(&state.source), &ranks, state.resolved)?);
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
        "interp": p.resolved().to_string(),
        "interp_joint": p.is_joint(),
        "interps": p.interps().map(|i| i.iter().map(|i| i.name()).collect::<Vec<_>>()),
        "table": p.is_joint().then(|| {
            let size = |s: Surface| table_size(s, per);
            json!({ "sphere": size(Surface::Sphere), "cylinder": size(Surface::Cylinder) })
        }),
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

    fn surface(&self) -> Result<Surface> {
        let v = self.get("surface")?;
        match v.parse() {
            Ok(s @ (Surface::Sphere | Surface::Cylinder)) => Ok(s),
            _ => Err(ViewError::Request { name: "surface", detail: format!("{v:?} is not sphere or cylinder") }),
        }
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
