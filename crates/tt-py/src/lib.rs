//! # tt-py: the `tensortextures` Python package
//!
//! A thin PyO3 layer over the Rust crates, built into an abi3 wheel by maturin (`pip install ./crates/tt-py`):
//! [`tt_io::model_file::load_model`] behind `tensortextures.load`, `tt render`'s own frame function
//! ([`tt_report::render::render_frame`]) behind `Model.render`, [`tt_render::Renderer::eval_into`] behind
//! `Model.eval`, and the `tt fit` / `tt compress` / `tt eval` jobs with their JSON summaries as dictionaries. The
//! Python side (`python/tensortextures/`) adds argument checks, type stubs and the Mitsuba 3 BSDF
//! (`tensortextures.mitsuba`). Errors are Python exceptions carrying the CLI's messages: `OSError` (or
//! `FileNotFoundError`) when a file is missing, unreadable or corrupt, `ValueError` for bad arguments.
//!
//! The library is an extension module, so its example is Python (`tests/test_model.py` runs the same calls;
//! docs/python.md has more):
//!
//! ```python
//! import numpy as np, tensortextures as tt
//!
//! m = tt.load("coins.safetensors")
//! img = m.render(view=(30, 45), light=(60, 200))            # H × W × C float32, as `tt render` writes EXR
//! wi = np.array([[0.0, 0.0, 1.0]]); wo = np.array([[0.5, 0.0, 0.866]])
//! rgb = m.eval(np.array([[0.25, 0.75]]), wi, wo)           # (1, C): the BTF at uv with light wi, view wo
//! ```
#![deny(missing_docs)]
#![deny(unsafe_op_in_unsafe_fn)]

use std::error::Error as StdError;
use std::path::PathBuf;
use std::sync::OnceLock;

use numpy::ndarray::{ArrayView, ArrayView1, ArrayView2, ShapeBuilder};
use numpy::{PyArray, PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::{PyFileNotFoundError, PyOSError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use tt_core::{BasisValues, Direction, TensorTexture, ValueEncoding};
use tt_io::model_file::{load_model, LoadedModel};
use tt_render::{Interp, Renderer, Surface};
use tt_report::json::Json;
use tt_report::{NoProgress, Progress};

/// The interpolants, in the order of the renderer cache.
const INTERPS: [Interp; 6] = [
    Interp::Auto,
    Interp::Barycentric,
    Interp::NaturalNeighbor,
    Interp::ThinPlate,
    Interp::PositiveThinPlate,
    Interp::HalfVector,
];

/// One renderer per interpolant, built on first use (triangulation and the `auto` cross-validation run once).
struct Renderers<'a> {
    model: &'a TensorTexture,
    cache: [OnceLock<Renderer<'a>>; 6],
}

self_cell::self_cell!(
    /// A loaded model file and the renderers that borrow its model.
    struct Cell {
        owner: LoadedModel,
        #[not_covariant]
        dependent: Renderers,
    }
);

/// The renderer of `interp` in `r`, built on first use.
fn renderer<'r, 'a>(r: &'r Renderers<'a>, interp: Interp) -> PyResult<&'r Renderer<'a>> {
    let k = INTERPS.iter().position(|&i| i == interp).unwrap_or(0);
    if let Some(x) = r.cache[k].get() {
        return Ok(x);
    }
    let built = Renderer::new(r.model, interp).map_err(|e| to_py_err(&e))?;
    // Another thread may have set it meanwhile: either renderer is the same.
    let _ = r.cache[k].set(built);
    r.cache[k].get().ok_or_else(|| PyValueError::new_err("renderer cache"))
}

/// The CLI's one-line message of an error and its causes (a cause already in the text is not repeated).
fn message(e: &(dyn StdError + 'static)) -> String {
    let mut msg = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        let t = c.to_string();
        if !msg.contains(&t) {
            msg.push_str(": ");
            msg.push_str(&t);
        }
        cause = c.source();
    }
    msg
}

/// `OSError` (`FileNotFoundError` for a missing file) when a file is involved in `e` or its causes, else
/// `ValueError`; the message is the CLI's.
fn to_py_err(e: &(dyn StdError + 'static)) -> PyErr {
    let msg = message(e);
    let mut cause: Option<&(dyn StdError + 'static)> = Some(e);
    let mut file = false;
    while let Some(c) = cause {
        if let Some(io) = c.downcast_ref::<std::io::Error>() {
            if io.kind() == std::io::ErrorKind::NotFound {
                return PyFileNotFoundError::new_err(msg);
            }
            file = true;
        }
        // The job errors wrap the file errors transparently (their source is the wrapped error's source).
        if let Some(r) = c.downcast_ref::<tt_report::ReportError>() {
            use tt_report::ReportError as R;
            file |= matches!(
                r,
                R::Dataset(_) | R::ModelFile(_) | R::Write(_) | R::Cache(_) | R::Btf(_) | R::CreateDir { .. }
            );
        }
        file |= c.is::<tt_io::model_file::ModelFileError>()
            || c.is::<tt_io::dataset::DatasetError>()
            || c.is::<tt_io::write::WriteError>()
            || c.is::<tt_io::btf::BtfError>()
            || c.is::<tt_io::dataset::cache::CacheError>();
        cause = c.source();
    }
    if file {
        PyOSError::new_err(msg)
    } else {
        PyValueError::new_err(msg)
    }
}

/// Parses an interpolant name (`None`: the CLI's default, `auto`).
fn parse_interp(interp: Option<&str>) -> PyResult<Interp> {
    match interp {
        None => Ok(Interp::default()),
        Some(s) => s.parse::<Interp>().map_err(|e| PyValueError::new_err(format!("interp: {e}"))),
    }
}

/// A direction from `(θ, φ)` in degrees, as `tt render --view/--light` takes it.
fn direction(arg: &str, (t, p): (f64, f64)) -> PyResult<Direction> {
    Direction::from_degrees(t, p).map_err(|e| PyValueError::new_err(format!("{arg}: {e} ({arg}=({t}, {p}))")))
}

/// Prints each stage of a job on stderr.
struct StderrProgress;

impl Progress for StderrProgress {
    fn begin(&self, what: &str, total: Option<usize>) {
        match total {
            Some(n) => eprintln!("{what} ({n})"),
            None => eprintln!("{what}"),
        }
    }
    fn message(&self, text: &str) {
        eprintln!("  {text}");
    }
}

fn progress(on: bool) -> &'static dyn Progress {
    if on {
        &StderrProgress
    } else {
        &NoProgress
    }
}

/// A TensorTextures (or PCA) model loaded from a file: the basis stays memory-mapped.
#[pyclass(module = "tensortextures._native", frozen)]
struct Model {
    cell: Cell,
    path: PathBuf,
}

impl Model {
    fn model(&self) -> &TensorTexture {
        &self.cell.borrow_owner().model
    }
}

/// `values` (N × C) re-encoded for `linear`: the linear radiance when asked (sRGB-decoding an 8/16-bit model that
/// was not linearised), else the stored values as `tt render` writes them (sRGB-encoding a linearised model).
fn encode_values(model: &TensorTexture, values: &mut [f32], linear: bool) {
    let f = model.format;
    if linear {
        if f.encoding != ValueEncoding::Float && !f.linearized {
            values.iter_mut().for_each(|v| *v = tt_io::srgb::decode(v.clamp(0.0, 1.0)));
        }
    } else {
        tt_report::stored::to_stored_pixels(model, values, f.channels, false);
    }
}

/// `x` as a C-contiguous 2-D float64 array: any real (float, integer or bool) array-like is converted; anything
/// else is a `TypeError` (or `ValueError` for the wrong number of dimensions) naming `arg`.
fn float_rows<'py>(py: Python<'py>, arg: &str, x: &Bound<'py, PyAny>) -> PyResult<PyReadonlyArray2<'py, f64>> {
    let np = py.import("numpy")?;
    let a = np.call_method1("asarray", (x,)).map_err(|e| PyTypeError::new_err(format!("{arg}: not an array: {e}")))?;
    let kind: String = a.getattr("dtype")?.getattr("kind")?.extract()?;
    if !matches!(kind.as_str(), "f" | "i" | "u" | "b") {
        let dtype = a.getattr("dtype")?.str()?.to_string();
        return Err(PyTypeError::new_err(format!("{arg}: expected a real (float) array, got dtype {dtype}")));
    }
    let kw = PyDict::new(py);
    kw.set_item("dtype", "float64")?;
    let a = np.call_method("ascontiguousarray", (a,), Some(&kw))?;
    let ndim: usize = a.getattr("ndim")?.extract()?;
    if ndim != 2 {
        let shape = a.getattr("shape")?.str()?.to_string();
        return Err(PyValueError::new_err(format!("{arg}: expected a 2-D array (N rows), got shape {shape}")));
    }
    Ok(a.cast_into::<PyArray2<f64>>()?.readonly())
}

/// A contiguous (N, K) float64 array as `[[f64; K]]`, or a `ValueError` naming `arg`.
fn rows<'a, const K: usize>(arg: &str, a: &'a PyReadonlyArray2<'_, f64>) -> PyResult<&'a [[f64; K]]> {
    let shape = a.shape();
    if shape[1] != K {
        return Err(PyValueError::new_err(format!("{arg}: expected an array of shape (N, {K}), got {shape:?}")));
    }
    let s = a.as_slice().map_err(|_| PyValueError::new_err(format!("{arg}: the array must be C-contiguous")))?;
    bytemuck::try_cast_slice(s).map_err(|e| PyValueError::new_err(format!("{arg}: {e}")))
}

#[pymethods]
impl Model {
    /// The model file's path.
    #[getter]
    fn path(&self) -> PathBuf {
        self.path.clone()
    }

    /// Texture width in pixels.
    #[getter]
    fn width(&self) -> usize {
        self.model().format.width
    }

    /// Texture height in pixels.
    #[getter]
    fn height(&self) -> usize {
        self.model().format.height
    }

    /// Channels per pixel (1 grey, 3 RGB).
    #[getter]
    fn channels(&self) -> usize {
        self.model().format.channels
    }

    /// The stored values' encoding: `unorm8`, `unorm16` (sRGB-encoded display values in [0, 1]) or `float`
    /// (linear HDR).
    #[getter]
    fn encoding(&self) -> &'static str {
        match self.model().format.encoding {
            ValueEncoding::Unorm8 => "unorm8",
            ValueEncoding::Unorm16 => "unorm16",
            ValueEncoding::Float => "float",
        }
    }

    /// True when the model was fitted in linear light (`tt fit --linearize`); renders are re-encoded to sRGB.
    #[getter]
    fn linearized(&self) -> bool {
        self.model().format.linearized
    }

    /// The basis T as a read-only view of the file's memory (no copy): shape (H, W, C, R₁, R₂) in the model's
    /// mode order (one rank for a PCA model), float32 or float16.
    #[getter]
    fn basis<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyAny>> {
        let this = slf.get();
        let m = this.model();
        let f = m.format;
        let mut shape = vec![f.height, f.width, f.channels];
        shape.extend_from_slice(m.basis.ranks());
        let owner = slf.clone().into_any();
        let arr = match m.basis.values() {
            BasisValues::F32(s) => {
                let v = ArrayView::from_shape(shape, s.as_ref().as_ref())
                    .map_err(|e| PyValueError::new_err(format!("basis: {e}")))?;
                // SAFETY: the values live in `this`'s loaded model (a memory map or an owned buffer held by an Arc
                // that the model keeps), which `owner` keeps alive for as long as the array exists; the model is
                // frozen, so they never change or move, and the array is marked read-only below.
                unsafe { PyArray::borrow_from_array(&v, owner) }.into_any()
            }
            BasisValues::F16(s) => {
                let v = ArrayView::from_shape(shape, s.as_ref().as_ref())
                    .map_err(|e| PyValueError::new_err(format!("basis: {e}")))?;
                // SAFETY: as above.
                unsafe { PyArray::borrow_from_array(&v, owner) }.into_any()
            }
        };
        arr.getattr("flags")?.setattr("writeable", false)?;
        Ok(arr)
    }

    /// The factor modes, in the model's order: a list of dicts with `name`, `directions` (n × 2, θ and φ in
    /// degrees), `u` (Û, n × rank, a read-only view), `sigma` (σ, a read-only view) and `merges` (the merged
    /// modes of a PCA model's joint mode, else empty).
    #[getter]
    fn modes<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyList>> {
        let py = slf.py();
        let this = slf.get();
        let list = PyList::empty(py);
        for mode in &this.model().modes {
            let d = PyDict::new(py);
            d.set_item("name", &mode.name)?;
            let dirs: Vec<f64> = mode.directions.iter().flat_map(|x| [x.theta_deg(), x.phi_deg()]).collect();
            let dirs = PyArray1::from_vec(py, dirs).reshape([mode.directions.len(), 2])?;
            d.set_item("directions", dirs)?;
            let (n, r) = mode.u.shape();
            let u = ArrayView2::from_shape((n, r).f(), mode.u.as_slice())
                .map_err(|e| PyValueError::new_err(format!("u: {e}")))?;
            // SAFETY: Û and σ live in the frozen model that `slf` owns and keeps alive; read-only below.
            let u = unsafe { PyArray2::borrow_from_array(&u, slf.clone().into_any()) };
            u.getattr("flags")?.setattr("writeable", false)?;
            d.set_item("u", u)?;
            let sigma = ArrayView1::from(&mode.sigma[..]);
            // SAFETY: as above.
            let sigma = unsafe { PyArray1::borrow_from_array(&sigma, slf.clone().into_any()) };
            sigma.getattr("flags")?.setattr("writeable", false)?;
            d.set_item("sigma", sigma)?;
            d.set_item("merges", mode.merges.iter().map(|m| m.name.clone()).collect::<Vec<_>>())?;
            list.append(d)?;
        }
        Ok(list)
    }

    /// `tt render` of this model: the texture itself (eq. 8) when `surface` is None, else the surface seen by the
    /// orthographic camera (alpha last), as H × W × C float32 values in the model's stored encoding (what `tt
    /// render -o OUT.exr` writes).
    #[pyo3(signature = (view, light, interp=None, surface=None, size=None, tile=1.0))]
    #[allow(clippy::too_many_arguments)] // the Python keyword arguments of `tt render`
    fn render<'py>(
        &self,
        py: Python<'py>,
        view: (f64, f64),
        light: (f64, f64),
        interp: Option<&str>,
        surface: Option<&str>,
        size: Option<(usize, usize)>,
        tile: f64,
    ) -> PyResult<Bound<'py, PyAny>> {
        let interp = parse_interp(interp)?;
        let surface = match surface {
            None => None,
            Some(s) => Some(s.parse::<Surface>().map_err(|e| PyValueError::new_err(format!("surface: {e}")))?),
        };
        let size = size.unwrap_or((256, 256));
        if size.0 == 0 || size.1 == 0 || size.0 > 16384 || size.1 > 16384 {
            return Err(PyValueError::new_err(format!(
                "size: width and height must be whole numbers in 1..=16384, got {size:?}"
            )));
        }
        if !(tile.is_finite() && tile > 0.0) {
            return Err(PyValueError::new_err(format!("tile: must be a positive number, got {tile}")));
        }
        let (v, l) = (direction("view", view)?, direction("light", light)?);
        let frame = py.detach(|| {
            self.cell.with_dependent(|_, r| -> PyResult<tt_report::render::Frame> {
                let rr = renderer(r, interp)?;
                tt_report::render::render_frame(rr, surface, v, l, size, tile, interp).map_err(|e| to_py_err(&e))
            })
        })?;
        let shape = [frame.height, frame.width, frame.channels];
        Ok(PyArray1::from_vec(py, frame.data).reshape(shape)?.into_any())
    }

    /// The BTF at N points: `uv` (N × 2, texture repeats; u along the image columns, v up the image, tiled
    /// outside [0, 1)), `wi` and `wo` (N × 3, the local light and view directions in the texture frame), float64
    /// and C-contiguous. Returns N × C float32: the stored values, or linear radiance with `linear`.
    #[pyo3(signature = (uv, wi, wo, interp=None, linear=false))]
    fn eval<'py>(
        &self,
        py: Python<'py>,
        uv: &Bound<'py, PyAny>,
        wi: &Bound<'py, PyAny>,
        wo: &Bound<'py, PyAny>,
        interp: Option<&str>,
        linear: bool,
    ) -> PyResult<Bound<'py, PyAny>> {
        let interp = parse_interp(interp)?;
        let (uv, wi, wo) = (float_rows(py, "uv", uv)?, float_rows(py, "wi", wi)?, float_rows(py, "wo", wo)?);
        let (uv_s, wi_s, wo_s) = (rows::<2>("uv", &uv)?, rows::<3>("wi", &wi)?, rows::<3>("wo", &wo)?);
        let c = self.model().format.channels;
        let n = uv_s.len();
        let out = py.detach(|| {
            self.cell.with_dependent(|owner, r| -> PyResult<Vec<f32>> {
                let rr = renderer(r, interp)?;
                let mut out = vec![0.0f32; n * c];
                rr.eval_into(uv_s, wi_s, wo_s, interp, &mut out).map_err(|e| to_py_err(&e))?;
                encode_values(&owner.model, &mut out, linear);
                Ok(out)
            })
        })?;
        Ok(PyArray1::from_vec(py, out).reshape([n, c])?.into_any())
    }

    fn __repr__(&self) -> String {
        let m = self.model();
        let ranks: Vec<String> = m.modes.iter().map(|x| format!("{} {}", x.name, x.rank())).collect();
        format!(
            "Model('{}', {}×{}×{} {}, {})",
            self.path.display(),
            m.format.width,
            m.format.height,
            m.format.channels,
            self.encoding(),
            ranks.join(", ")
        )
    }
}

/// Loads and validates a model file (memory-mapped), as `tt` does.
#[pyfunction]
fn load(py: Python<'_>, path: PathBuf) -> PyResult<Model> {
    let p = path.clone();
    let lm = py.detach(|| load_model(&p)).map_err(|e| to_py_err(&e))?;
    // The model must render (two modes named illum and view, or a joint one merging them): checked now.
    Renderer::new(&lm.model, Interp::Barycentric).map_err(|e| {
        PyValueError::new_err(format!("{}: {}", path.display(), message(&e as &(dyn StdError + 'static))))
    })?;
    let cell = Cell::new(lm, |lm| Renderers { model: &lm.model, cache: Default::default() });
    Ok(Model { cell, path })
}

/// A JSON summary as Python objects.
fn json_to_py<'py>(py: Python<'py>, j: &Json) -> PyResult<Bound<'py, PyAny>> {
    Ok(match j {
        Json::Null => py.None().into_bound(py),
        Json::Bool(b) => b.into_pyobject(py)?.to_owned().into_any(),
        Json::Num(x) if !x.is_finite() => py.None().into_bound(py),
        Json::Num(x) if x.fract() == 0.0 && x.abs() < 9.0e15 => (*x as i64).into_pyobject(py)?.into_any(),
        Json::Num(x) => x.into_pyobject(py)?.into_any(),
        Json::Str(s) => s.into_pyobject(py)?.into_any(),
        Json::Arr(v) => {
            let l = PyList::empty(py);
            for x in v {
                l.append(json_to_py(py, x)?)?;
            }
            l.into_any()
        }
        Json::Obj(kv) => {
            let d = PyDict::new(py);
            for (k, v) in kv {
                d.set_item(k, json_to_py(py, v)?)?;
            }
            d.into_any()
        }
    })
}

/// Ranks by mode name from the optional arguments, refusing 0 as the CLI does.
fn ranks(illum_rank: Option<usize>, view_rank: Option<usize>) -> Vec<(String, usize)> {
    let mut r = Vec::new();
    if let Some(n) = illum_rank {
        r.push((tt_report::ILLUM.to_string(), n));
    }
    if let Some(n) = view_rank {
        r.push((tt_report::VIEW.to_string(), n));
    }
    r
}

/// The CLI's message for a rank error (`rank must be at least 1 (illum_rank=0)`), else the job's own.
fn job_err(e: tt_report::ReportError) -> PyErr {
    use tt_report::ReportError as R;
    let arg = |mode: &str| {
        if mode.contains(tt_core::mode::JOINT_SEPARATOR) {
            "basis".to_string()
        } else {
            format!("{mode}_rank")
        }
    };
    match &e {
        R::RankZero { mode } => PyValueError::new_err(format!("{}: must be at least 1", arg(mode))),
        R::RankTooLarge { mode, rank, limit } => {
            PyValueError::new_err(format!("{}: {rank} is larger than {limit}", arg(mode)))
        }
        _ => to_py_err(&e),
    }
}

/// HOOI's stopping rule from the optional arguments.
fn hooi(max_iter: Option<usize>, tol: Option<f64>) -> PyResult<tt_core::hooi::HooiOptions> {
    let mut h = tt_core::hooi::HooiOptions::default();
    if let Some(n) = max_iter {
        h.max_iter = n;
    }
    if let Some(t) = tol {
        if !(t.is_finite() && t >= 0.0) {
            return Err(PyValueError::new_err(format!("tol: must be a finite number ≥ 0, got {t}")));
        }
        h.tol = t;
    }
    Ok(h)
}

/// The method: `tensortextures` (default) or `pca` with an optional basis count.
fn is_pca(method: &str, basis: Option<usize>, has_ranks: bool) -> PyResult<bool> {
    match method {
        "tensortextures" | "tt" => {
            if basis.is_some() {
                return Err(PyValueError::new_err("basis: applies to method=\"pca\" only"));
            }
            Ok(false)
        }
        "pca" => {
            if has_ranks {
                return Err(PyValueError::new_err(
                    "illum_rank/view_rank: a PCA model has one basis count (basis=K), not mode ranks",
                ));
            }
            if basis == Some(0) {
                return Err(PyValueError::new_err("basis: the basis count must be at least 1 (basis=0)"));
            }
            Ok(true)
        }
        m => Err(PyValueError::new_err(format!("method: unknown method \"{m}\" (expected tensortextures, pca)"))),
    }
}

/// `tt fit DIR -o OUTPUT`: returns the `--json` summary as a dict.
#[pyfunction]
#[pyo3(signature = (folder, output, illum_rank=None, view_rank=None, max_iter=None, tol=None, linearize=false,
    f16=false, method="tensortextures", basis=None, cache_dir=None, memory=None, progress=false))]
#[allow(clippy::too_many_arguments)]
fn fit<'py>(
    py: Python<'py>,
    folder: PathBuf,
    output: PathBuf,
    illum_rank: Option<usize>,
    view_rank: Option<usize>,
    max_iter: Option<usize>,
    tol: Option<f64>,
    linearize: bool,
    f16: bool,
    method: &str,
    basis: Option<usize>,
    cache_dir: Option<PathBuf>,
    memory: Option<&str>,
    progress: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let memory = budget(memory)?;
    let ranks = ranks(illum_rank, view_rank);
    let pca = is_pca(method, basis, !ranks.is_empty())?;
    let job = tt_report::fit::FitJob {
        dir: folder.clone(),
        output,
        ranks,
        hooi: hooi(max_iter, tol)?,
        linearize,
        f16,
        cache_dir: cache_dir.or_else(|| std::env::var_os("TT_CACHE_DIR").map(PathBuf::from)),
        record_time: false,
        memory,
    };
    let p = self::progress(progress);
    let is_btf = tt_io::btf::is_btf(&folder);
    if pca && is_btf {
        return Err(PyValueError::new_err(format!(
            "method: pca fits a folder of images; for a .btf file, fit TensorTextures and compress(method=\"pca\") ({})",
            folder.display()
        )));
    }
    let s = py
        .detach(|| {
            if pca {
                tt_report::pca::fit_folder_pca(&job, basis, p)
            } else if is_btf {
                tt_report::btf::fit_btf(&job, p)
            } else {
                tt_report::fit::fit_folder(&job, p)
            }
        })
        .map_err(job_err)?;
    json_to_py(py, &tt_report::summary_json::model_json(&s))
}

/// The memory budget of a call: `memory` as `tt --memory` takes it ("2G", "512MiB"), else the machine's available
/// memory now.
fn budget(memory: Option<&str>) -> PyResult<tt_io::budget::MemoryBudget> {
    match memory {
        None => Ok(tt_io::budget::MemoryBudget::default()),
        Some(s) => tt_io::budget::parse_size(s)
            .map(tt_io::budget::MemoryBudget::new)
            .map_err(|e| PyValueError::new_err(format!("memory: {e}"))),
    }
}

/// `tt compress MODEL -o OUTPUT`: returns the `--json` summary as a dict.
#[pyfunction]
#[pyo3(signature = (model, output, illum_rank=None, view_rank=None, max_iter=None, tol=None, f16=false,
    method="tensortextures", basis=None, report=None, heldout=None, interp=None, memory=None, progress=false))]
#[allow(clippy::too_many_arguments)]
fn compress<'py>(
    py: Python<'py>,
    model: PathBuf,
    output: PathBuf,
    illum_rank: Option<usize>,
    view_rank: Option<usize>,
    max_iter: Option<usize>,
    tol: Option<f64>,
    f16: bool,
    method: &str,
    basis: Option<usize>,
    report: Option<PathBuf>,
    heldout: Option<PathBuf>,
    interp: Option<&str>,
    memory: Option<&str>,
    progress: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let memory = budget(memory)?;
    let ranks = ranks(illum_rank, view_rank);
    let pca = is_pca(method, basis, !ranks.is_empty())?;
    if heldout.is_some() && report.is_none() {
        return Err(PyValueError::new_err("heldout: needs report=DIR"));
    }
    let heldout_interp = match interp {
        None => tt_report::fig8::HELDOUT_INTERP,
        s => parse_interp(s)?,
    };
    let job = tt_report::compress::CompressJob {
        model,
        output,
        ranks,
        hooi: hooi(max_iter, tol)?,
        f16,
        report,
        heldout,
        heldout_interp,
        memory,
    };
    let p = self::progress(progress);
    let s = py
        .detach(|| {
            if pca {
                tt_report::pca::compress_model_pca(&job, basis, p)
            } else {
                tt_report::compress::compress_model(&job, p)
            }
        })
        .map_err(job_err)?;
    json_to_py(py, &tt_report::summary_json::model_json(&s))
}

/// `tt eval MODEL FOLDER`: the model at the directions of a folder of images; returns the `--json` summary.
#[pyfunction]
#[pyo3(signature = (model, folder, interp=None, memory=None, progress=false))]
fn evaluate<'py>(
    py: Python<'py>,
    model: PathBuf,
    folder: PathBuf,
    interp: Option<&str>,
    memory: Option<&str>,
    progress: bool,
) -> PyResult<Bound<'py, PyAny>> {
    let interp = parse_interp(interp)?;
    let memory = budget(memory)?;
    let p = self::progress(progress);
    let s = py.detach(|| tt_report::eval::evaluate(&model, &folder, interp, &memory, p)).map_err(job_err)?;
    json_to_py(py, &tt_report::summary_json::eval_json(&s))
}

/// Reads an image file as `tt` decodes it (PNG, JPEG, EXR; alpha dropped): H × W × C float32, 8/16-bit values
/// scaled to [0, 1].
#[pyfunction]
fn read_image<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyAny>> {
    let (info, v) =
        py.detach(|| tt_io::dataset::read_image(&path, false, &Default::default())).map_err(|e| to_py_err(&e))?;
    Ok(PyArray1::from_vec(py, v).reshape([info.height, info.width, info.channels])?.into_any())
}

/// The native module `tensortextures._native`.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Model>()?;
    m.add_function(wrap_pyfunction!(load, m)?)?;
    m.add_function(wrap_pyfunction!(fit, m)?)?;
    m.add_function(wrap_pyfunction!(compress, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate, m)?)?;
    m.add_function(wrap_pyfunction!(read_image, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
