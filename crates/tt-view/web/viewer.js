// tt view: the TensorTexture basis in half-float array textures, eq. (8)/(9) per pixel in a fragment shader.
// The scene (camera, objects, UVs, tangent frames) is tt_render::surface's; see crates/tt-view/src/layout.rs for
// the texture layouts and crates/tt-view/src/table.rs for the joint interpolant's table of weights.

const $ = (id) => document.getElementById(id);
const DEG = Math.PI / 180;
const MAX_THETA = Math.PI / 2 - 1e-6;
const SURFACES = ["plane", "sphere", "cylinder"];

const params = new URLSearchParams(location.search);
const pair = (name, dflt) => {
  const v = (params.get(name) || "").split(",").map(Number);
  return v.length === 2 && v.every(Number.isFinite) ? v : dflt;
};
const state = {
  light: pair("light", [45, 0]),
  view: pair("view", [0, 0]),
  surface: SURFACES.includes(params.get("surface")) ? params.get("surface") : "plane",
  tile: Number(params.get("tile")) > 0 ? Number(params.get("tile")) : 1,
  exposure: Number.isFinite(Number(params.get("exposure"))) ? Number(params.get("exposure") || 0) : 0,
};
const size = Math.max(16, Math.min(4096, Number(params.get("size")) || 512));

const canvas = $("view");
canvas.width = canvas.height = size;
canvas.style.width = canvas.style.height = size + "px";
$("panel").style.left = size + 8 + "px";

function fail(msg) {
  $("status").textContent = "error: " + msg;
  throw new Error(msg);
}

const gl = canvas.getContext("webgl2", { antialias: false, preserveDrawingBuffer: true, premultipliedAlpha: true });
if (!gl) fail("WebGL2 is not available in this browser");

// ---------------------------------------------------------------------------------------------------------------
// The scene of tt_render::surface, in f64 on the CPU side.

const unit = ([t, p]) => [Math.sin(t * DEG) * Math.cos(p * DEG), Math.sin(t * DEG) * Math.sin(p * DEG), Math.cos(t * DEG)];
const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
const normalize = (a) => { const n = Math.hypot(...a); return n > 0 ? a.map((x) => x / n) : a; };

// camera_frame: up is world +y projected onto the image plane, right = up × view.
function cameraFrame(view) {
  const v = unit(view);
  const y = [0, 1, 0];
  const up = normalize(y.map((x, i) => x - dot(y, v) * v[i]));
  return [cross(up, v), up, v];
}

// frame_half_size: the largest extent of the object's bounding box along the image axes.
function frameHalfSize(surface, cam) {
  if (surface === "sphere") return 1;
  const corners = [];
  if (surface === "plane") for (const x of [-1, 1]) for (const y of [-1, 1]) corners.push([x, y, 0]);
  else for (const x of [-1, 1]) for (const y of [-1, 1]) for (const z of [-1, 1]) corners.push([x, y, z]);
  return Math.max(1e-9, ...corners.map((c) => Math.max(Math.abs(dot(c, cam[0])), Math.abs(dot(c, cam[1])))));
}

// ---------------------------------------------------------------------------------------------------------------
// Shaders.

const VS = `#version 300 es
void main() {
  vec2 p = vec2(float((gl_VertexID << 1) & 2), float(gl_VertexID & 2));
  gl_Position = vec4(2.0 * p - 1.0, 0.0, 1.0);
}`;

function fragmentShader(m) {
  const [ra, rb] = m.ranks;
  return `#version 300 es
precision highp float;
precision highp int;
precision highp sampler2DArray;
#define RA ${ra}
#define RB ${rb}
#define NA ${Math.ceil(ra / 4)}
#define NB ${Math.ceil(rb / 4)}
#define G ${m.groups}
#define C ${m.channels}
#define ILLUM_FIRST ${m.illum === 0 ? 1 : 0}
#define JOINT ${m.interp_joint ? 1 : 0}
const float PI = 3.14159265358979;
uniform sampler2DArray uBasis;
uniform int uSurface;
uniform vec3 uRight, uUp, uViewW, uLightW;
uniform float uHalf, uTile, uGain;
uniform vec2 uSize;
uniform bool uLinearized;
#if JOINT
// The joint interpolant's eq. (8) weights W, G layers: the plane's one W (1 × 1 texels), or a curved surface's
// table of W over its (u, v) before tiling, uTableRows rows (crates/tt-view/src/table.rs).
uniform sampler2DArray uW;
uniform float uTableRows;
#else
uniform sampler2DArray uGridA, uGridB;
uniform vec4 uA[NA];
uniform vec4 uB[NB];
#endif
out vec4 outColor;

// tt_render::surface::intersect: the first front-facing hit, its UV and tangent frame.
bool intersect(vec3 o, vec3 d, out vec2 uv, out vec3 T, out vec3 B, out vec3 N) {
  if (uSurface == 0) {
    if (abs(d.z) <= 1e-12) return false;
    float s = -o.z / d.z;
    vec3 p = o + s * d;
    if (s <= 0.0 || abs(p.x) > 1.0 || abs(p.y) > 1.0) return false;
    uv = vec2((p.x + 1.0) / 2.0, (p.y + 1.0) / 2.0);
    T = vec3(1, 0, 0); B = vec3(0, 1, 0); N = vec3(0, 0, 1);
    return true;
  }
  if (uSurface == 1) {
    float a = dot(d, d), b = dot(o, d), c = dot(o, o) - 1.0;
    float disc = b * b - a * c;
    if (disc < 0.0) return false;
    float s = (-b - sqrt(disc)) / a;
    if (s <= 0.0) return false;
    vec3 n = normalize(o + s * d);
    float lam = atan(n.x, n.z), beta = asin(clamp(n.y, -1.0, 1.0));
    float sl = sin(lam), cl = cos(lam), sb = sin(beta), cb = cos(beta);
    uv = vec2(lam / PI + 0.5, beta / PI + 0.5);
    T = vec3(cl, 0, -sl); B = vec3(-sl * sb, cb, -cl * sb); N = n;
    return true;
  }
  float a = d.x * d.x + d.z * d.z, b = o.x * d.x + o.z * d.z, c = o.x * o.x + o.z * o.z - 1.0;
  float disc = b * b - a * c;
  if (a <= 1e-12 || disc < 0.0) return false;
  float s = (-b - sqrt(disc)) / a;
  vec3 p = o + s * d;
  if (s <= 0.0 || abs(p.y) > 1.0) return false;
  float lam = atan(p.x, p.z), sl = sin(lam), cl = cos(lam);
  uv = vec2(lam / PI + 0.5, (p.y + 1.0) / 2.0);
  T = vec3(cl, 0, -sl); B = vec3(0, 1, 0); N = vec3(sl, 0, cl);
  return true;
}

// The direction grids' texture coordinate of a local direction: the stereographic projection after
// tt_render::hemisphere::clamped_unit (θ clamped just below 90°, keeping the azimuth).
vec2 gridCoord(vec3 u) {
  u = normalize(u);
  const float ZMIN = ${Math.cos(MAX_THETA).toExponential(8)};
  if (u.z < ZMIN) {
    float h = length(u.xy);
    vec2 cs = h > 0.0 ? u.xy / h : vec2(1, 0);
    u = vec3(${Math.sin(MAX_THETA).toFixed(12)} * cs, ZMIN);
  }
  return (u.xy / (1.0 + u.z) + 1.0) * 0.5;
}

#if !JOINT
vec4 A[NA];
vec4 B[NB];

// Eq. (8)'s weight w_k = a_i b_j for the flat index k = i·RB + j over the model's mode order.
float weight(int k) {
  int i = min(k / RB, RA - 1);
  int j = k - (k / RB) * RB;
  return A[i >> 2][i & 3] * B[j >> 2][j & 3];
}
#endif

float encode(float x) {
  x = clamp(x, 0.0, 1.0);
  return x <= 0.0031308 ? 12.92 * x : 1.055 * pow(x, 1.0 / 2.4) - 0.055;
}

void main() {
  float px = 2.0 * uHalf / min(uSize.x, uSize.y);
  vec2 ab = (gl_FragCoord.xy - 0.5 * uSize) * px;
  vec3 o = ab.x * uRight + ab.y * uUp + (4.0 + 2.0 * uHalf) * uViewW;
  vec2 uv; vec3 T, Bt, N;
  if (!intersect(o, -uViewW, uv, T, Bt, N)) { outColor = vec4(0); return; }
  vec3 l = vec3(dot(uLightW, T), dot(uLightW, Bt), dot(uLightW, N));
  if (!(l.z > 0.0)) { outColor = vec4(0, 0, 0, 1); return; }
#if JOINT
  // The table's coordinate of the surface point: λ wraps, β's rows include both poles.
  vec2 wc = uSurface == 0 ? vec2(0.5) : vec2(uv.x * 0.5 + 0.25, (uv.y * (uTableRows - 1.0) + 0.5) / uTableRows);
#else
  vec3 v = vec3(dot(uViewW, T), dot(uViewW, Bt), dot(uViewW, N));
  if (uSurface == 0) {
    for (int i = 0; i < NA; i++) A[i] = uA[i];
    for (int i = 0; i < NB; i++) B[i] = uB[i];
  } else {
#if ILLUM_FIRST
    vec2 ga = gridCoord(l), gb = gridCoord(v);
#else
    vec2 ga = gridCoord(v), gb = gridCoord(l);
#endif
    for (int i = 0; i < NA; i++) A[i] = texture(uGridA, vec3(ga, float(i)));
    for (int i = 0; i < NB; i++) B[i] = texture(uGridB, vec3(gb, float(i)));
  }
#endif
  // Texture +y points up the image while texture row 0 is the top row: sample (u, -v), REPEAT-wrapped.
  vec2 st = vec2(uv.x, -uv.y) * uTile;
  vec4 acc = vec4(0);
  for (int g = 0; g < G; g++) {
#if JOINT
    vec4 w = texture(uW, vec3(wc, float(g)));
#else
    int k = 4 * g;
    vec4 w = vec4(weight(k), weight(k + 1), weight(k + 2), weight(k + 3));
#endif
    acc.r += dot(texture(uBasis, vec3(st, float(g))), w);
#if C > 1
    acc.g += dot(texture(uBasis, vec3(st, float(G + g))), w);
#endif
#if C > 2
    acc.b += dot(texture(uBasis, vec3(st, float(2 * G + g))), w);
#endif
  }
  vec3 rgb = C == 1 ? acc.rrr : (C == 2 ? vec3(acc.rg, 0) : acc.rgb);
  rgb *= uGain;
  if (uLinearized) rgb = vec3(encode(rgb.r), encode(rgb.g), encode(rgb.b));
  outColor = vec4(clamp(rgb, 0.0, 1.0), 1);
}`;
}

function compile(type, src) {
  const s = gl.createShader(type);
  gl.shaderSource(s, src);
  gl.compileShader(s);
  if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) fail("shader: " + gl.getShaderInfoLog(s));
  return s;
}

function arrayTexture(w, h, layers, data, filter, wrap) {
  const t = gl.createTexture();
  gl.bindTexture(gl.TEXTURE_2D_ARRAY, t);
  gl.pixelStorei(gl.UNPACK_ALIGNMENT, 1);
  gl.texImage3D(gl.TEXTURE_2D_ARRAY, 0, gl.RGBA16F, w, h, layers, 0, gl.RGBA, gl.HALF_FLOAT, data);
  gl.texParameteri(gl.TEXTURE_2D_ARRAY, gl.TEXTURE_MIN_FILTER, filter);
  gl.texParameteri(gl.TEXTURE_2D_ARRAY, gl.TEXTURE_MAG_FILTER, filter);
  for (const p of [gl.TEXTURE_WRAP_S, gl.TEXTURE_WRAP_T]) gl.texParameteri(gl.TEXTURE_2D_ARRAY, p, wrap);
  return t;
}

async function get(url, kind) {
  const r = await fetch(url);
  if (!r.ok) fail(`${url}: ${await r.text()}`);
  return kind === "json" ? r.json() : r.arrayBuffer();
}

// ---------------------------------------------------------------------------------------------------------------
// Start-up: metadata for this browser's limits, then the textures.

const maxLayers = gl.getParameter(gl.MAX_ARRAY_TEXTURE_LAYERS);
const maxSize = gl.getParameter(gl.MAX_TEXTURE_SIZE);
const model = await get(`model.json?layers=${maxLayers}&size=${maxSize}`, "json");
const ranksQ = "ranks=" + model.ranks.join(",");
const joint = model.interp_joint;
// A joint interpolant has no per-mode grids: its weights come per frame (W, or a table of W).
const [basisBuf, gridBuf] = await Promise.all([get("basis.bin?" + ranksQ), joint ? null : get("grid.bin?" + ranksQ)]);

const names = model.modes.map((m) => m.name);
$("info").textContent =
  `${model.width}×${model.height}, ${model.channels} channel(s), ${model.encoding}` +
  `${model.linearized ? " (linearized)" : ""}\nranks ${names.map((n, i) => `${n} ${model.ranks[i]}`).join(", ")}` +
  ` · ${(model.basis_bytes / 1048576).toFixed(1)} MiB of f16 basis in ${model.layers} layers` +
  `\ninterpolant ${model.interp}` +
  (joint ? ` (joint: W per frame on the plane, a table of W over (u, v) on the sphere ` +
    `${model.table.sphere.join("×")} and the cylinder ${model.table.cylinder[0]})` : "");
const pct = (x) => `${(100 * x).toFixed(2)}%`;
if (model.kind === "pca") {
  // The PCA's coefficients in their exact two-mode form (crates/tt-view/src/pca.rs): illum × view ranks.
  $("info").textContent +=
    `\nPCA, ${model.pca.rank} components (relative error ${pct(model.pca.rel_error)}), viewed as ` +
    `${model.pca.core_ranks.join("×")} light × view coefficients`;
}
if (model.reduced_from) {
  const what = model.kind === "pca" ? "HOOI of the PCA coefficients" : "HOOI";
  const extra = model.kind === "pca" ? ` (the reduction alone: ${pct(model.pca.reduction_rel_error)} of the PCA render)` : "";
  $("note").textContent =
    `Reduced for viewing from ranks ${model.reduced_from.join("×")} to ${model.ranks.join("×")} (${what}) to fit ` +
    `this browser (${maxLayers} texture layers, ${maxSize}² texels) and the basis memory cap; ` +
    `relative error ${pct(model.rel_error)}${extra}.`;
}

const prog = gl.createProgram();
gl.attachShader(prog, compile(gl.VERTEX_SHADER, VS));
gl.attachShader(prog, compile(gl.FRAGMENT_SHADER, fragmentShader(model)));
gl.linkProgram(prog);
if (!gl.getProgramParameter(prog, gl.LINK_STATUS)) fail("link: " + gl.getProgramInfoLog(prog));
gl.useProgram(prog);
const U = (n) => gl.getUniformLocation(prog, n);

gl.activeTexture(gl.TEXTURE0);
arrayTexture(model.width, model.height, model.layers, new Uint16Array(basisBuf), gl.LINEAR, gl.REPEAT);
const la = Math.ceil(model.ranks[0] / 4);
const lb = Math.ceil(model.ranks[1] / 4);
// The joint interpolant's W textures on unit 1: the plane's (f32, read exactly) and one table per curved surface
// (f16, blended by LINEAR filtering), allocated once and written per frame.
const wTextures = {};
function wTexture(surface) {
  if (wTextures[surface]) return wTextures[surface];
  const t = gl.createTexture();
  gl.activeTexture(gl.TEXTURE1);
  gl.bindTexture(gl.TEXTURE_2D_ARRAY, t);
  const [w, h] = surface === "plane" ? [1, 1] : model.table[surface];
  gl.texStorage3D(gl.TEXTURE_2D_ARRAY, 1, surface === "plane" ? gl.RGBA32F : gl.RGBA16F, w, h, model.groups);
  const filter = surface === "plane" ? gl.NEAREST : gl.LINEAR;
  gl.texParameteri(gl.TEXTURE_2D_ARRAY, gl.TEXTURE_MIN_FILTER, filter);
  gl.texParameteri(gl.TEXTURE_2D_ARRAY, gl.TEXTURE_MAG_FILTER, filter);
  gl.texParameteri(gl.TEXTURE_2D_ARRAY, gl.TEXTURE_WRAP_S, gl.REPEAT);
  gl.texParameteri(gl.TEXTURE_2D_ARRAY, gl.TEXTURE_WRAP_T, gl.CLAMP_TO_EDGE);
  return (wTextures[surface] = t);
}
if (joint) {
  gl.uniform1i(U("uW"), 1);
} else {
  const n = model.grid_size;
  gl.activeTexture(gl.TEXTURE1);
  arrayTexture(n, n, la, new Uint16Array(gridBuf, 0, la * n * n * 4), gl.LINEAR, gl.CLAMP_TO_EDGE);
  gl.activeTexture(gl.TEXTURE2);
  arrayTexture(n, n, lb, new Uint16Array(gridBuf, la * n * n * 8, lb * n * n * 4), gl.LINEAR, gl.CLAMP_TO_EDGE);
  gl.uniform1i(U("uGridA"), 1);
  gl.uniform1i(U("uGridB"), 2);
}
gl.uniform1i(U("uBasis"), 0);
gl.uniform1i(U("uLinearized"), model.linearized ? 1 : 0);
gl.bindVertexArray(gl.createVertexArray());

// ---------------------------------------------------------------------------------------------------------------
// Drawing.

const padded = (v, groups) => { const a = new Float32Array(groups * 4); a.set(v); return a; };
let coeffs = null; // the plane's representation vectors, for coeffsKey
let coeffsKey = "";

async function planeCoefficients() {
  const key = `view=${state.view.join(",")}&light=${state.light.join(",")}`;
  if (key !== coeffsKey) {
    const c = await get(`coeffs?${ranksQ}&${key}`, "json");
    coeffs = c.modes;
    coeffsKey = key;
  }
  return coeffs;
}

// The joint interpolant's weights of this frame into the surface's W texture: the plane's W from /coeffs, or the
// computed entries of a curved surface's table from /table.bin (runs along λ, each one texSubImage3D; the entries
// not sent are never sampled by a drawn pixel this frame, crates/tt-view/src/table.rs).
let wKey = "";
let wMs = 0;
async function jointWeights() {
  const dirs = `view=${state.view.join(",")}&light=${state.light.join(",")}`;
  const key = `${state.surface}&${dirs}`;
  if (key === wKey) return;
  const t0 = performance.now();
  const surface = state.surface;
  const tex = wTexture(surface);
  if (surface === "plane") {
    const c = await get(`coeffs?${ranksQ}&${dirs}`, "json");
    gl.activeTexture(gl.TEXTURE1);
    gl.bindTexture(gl.TEXTURE_2D_ARRAY, tex);
    const w = padded(c.weights, model.groups);
    gl.texSubImage3D(gl.TEXTURE_2D_ARRAY, 0, 0, 0, 0, 1, 1, model.groups, gl.RGBA, gl.FLOAT, w);
  } else {
    const buf = await get(`table.bin?${ranksQ}&surface=${surface}&${dirs}`);
    const head = new DataView(buf);
    const spans = head.getUint32(0, true);
    let at = 4 + 12 * spans;
    gl.activeTexture(gl.TEXTURE1);
    gl.bindTexture(gl.TEXTURE_2D_ARRAY, tex);
    gl.pixelStorei(gl.UNPACK_ALIGNMENT, 1);
    for (let s = 0; s < spans; s++) {
      const [j, i0, len] = [0, 1, 2].map((k) => head.getUint32(4 + 12 * s + 4 * k, true));
      const count = len * model.groups * 4;
      gl.texSubImage3D(gl.TEXTURE_2D_ARRAY, 0, i0, j, 0, len, 1, model.groups, gl.RGBA, gl.HALF_FLOAT,
        new Uint16Array(buf, at, count));
      at += 2 * count;
    }
  }
  wKey = key;
  wMs = performance.now() - t0;
}

// What a frame needs from the server: the plane's representation vectors (separable), nothing (separable curved
// surfaces: the grids), or the joint weights, written into their texture.
async function frameData() {
  if (joint) {
    await jointWeights();
    return null;
  }
  return state.surface === "plane" ? planeCoefficients() : null;
}

function draw(planeCoeffs) {
  const cam = cameraFrame(state.view);
  gl.uniform1i(U("uSurface"), SURFACES.indexOf(state.surface));
  gl.uniform3fv(U("uRight"), cam[0]);
  gl.uniform3fv(U("uUp"), cam[1]);
  gl.uniform3fv(U("uViewW"), cam[2]);
  gl.uniform3fv(U("uLightW"), unit(state.light));
  gl.uniform1f(U("uHalf"), frameHalfSize(state.surface, cam));
  gl.uniform1f(U("uTile"), state.tile);
  gl.uniform1f(U("uGain"), Math.pow(2, state.exposure));
  gl.uniform2f(U("uSize"), canvas.width, canvas.height);
  if (joint) {
    gl.activeTexture(gl.TEXTURE1);
    gl.bindTexture(gl.TEXTURE_2D_ARRAY, wTexture(state.surface));
    gl.uniform1f(U("uTableRows"), state.surface === "plane" ? 1 : model.table[state.surface][1]);
  }
  if (planeCoeffs) {
    gl.uniform4fv(U("uA"), padded(planeCoeffs[0], la));
    gl.uniform4fv(U("uB"), padded(planeCoeffs[1], lb));
  }
  gl.viewport(0, 0, canvas.width, canvas.height);
  gl.clearColor(0, 0, 0, 0);
  gl.clear(gl.COLOR_BUFFER_BIT);
  gl.drawArrays(gl.TRIANGLES, 0, 3);
}

// Waits for the GPU: a one-pixel read back.
const px = new Uint8Array(4);
const sync = () => gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, px);

let pending = false;
let again = false;
async function frame() {
  if (pending) { again = true; return; }
  pending = true;
  try {
    const c = await frameData();
    const t0 = performance.now();
    draw(c);
    sync();
    $("timing").textContent = `frame ${(performance.now() - t0).toFixed(1)} ms (${canvas.width}×${canvas.height})` +
      (joint ? `, weights ${wMs.toFixed(1)} ms from the server` : "");
    showDirections();
    $("status").textContent = "ready";
  } finally {
    pending = false;
  }
  if (again) { again = false; frame(); }
}

// ---------------------------------------------------------------------------------------------------------------
// Controls.

const fmt = (d) => `θ ${d[0].toFixed(1)}°, φ ${d[1].toFixed(1)}°`;
function showDirections() {
  $("dirs").textContent = `light ${fmt(state.light)}\nview  ${fmt(state.view)}`;
  $("dirs").style.whiteSpace = "pre";
  for (const [id, which, k] of [["lt", "light", 0], ["lp", "light", 1], ["vt", "view", 0], ["vp", "view", 1]]) {
    const v = state[which][k];
    if (document.activeElement !== $(id + "n")) $(id + "n").value = +v.toFixed(2);
    $(id).value = v;
  }
  $("expn").textContent = `${state.exposure >= 0 ? "+" : ""}${state.exposure.toFixed(1)} EV`;
}

const wrapPhi = (p) => ((p % 360) + 360) % 360;
for (const [id, which, k, lo, hi] of [["lt", "light", 0, 0, 90], ["lp", "light", 1, -1e9, 1e9], ["vt", "view", 0, 0, 89.9], ["vp", "view", 1, -1e9, 1e9]]) {
  const set = (x) => {
    if (!Number.isFinite(x)) return;
    state[which][k] = k === 1 ? wrapPhi(x) : Math.min(hi, Math.max(lo, x));
    frame();
  };
  $(id).addEventListener("input", (e) => set(Number(e.target.value)));
  $(id + "n").addEventListener("change", (e) => set(Number(e.target.value)));
}
$("surface").value = state.surface;
$("surface").addEventListener("change", (e) => { state.surface = e.target.value; frame(); });
$("tile").value = state.tile;
$("tile").addEventListener("change", (e) => { const t = Number(e.target.value); if (t > 0) { state.tile = t; frame(); } });
$("exposure").value = state.exposure;
$("exposure").addEventListener("input", (e) => { state.exposure = Number(e.target.value); frame(); });

// Dragging: the pointer's position over the canvas, seen from above, is the direction (image right = +x,
// image up = +y).
function dragTo(e) {
  const r = canvas.getBoundingClientRect();
  const x = (2 * (e.clientX - r.left)) / r.width - 1;
  const y = 1 - (2 * (e.clientY - r.top)) / r.height;
  const rad = Math.min(Math.hypot(x, y), 1);
  const which = e.shiftKey ? "view" : "light";
  const theta = Math.min(Math.asin(rad) / DEG, which === "view" ? 89.9 : 90);
  state[which] = [theta, wrapPhi(Math.atan2(y, x) / DEG)];
  frame();
}
canvas.addEventListener("pointerdown", (e) => { canvas.setPointerCapture(e.pointerId); dragTo(e); });
canvas.addEventListener("pointermove", (e) => { if (e.buttons & 1) dragTo(e); });

await frame();

// ?bench=N: N frames back to back (each waited for), frames per second in #bench (by performance.now, which
// headless Chromium virtualises under --virtual-time-budget: the fps example times page loads instead).
const bench = Number(params.get("bench")) || 0;
if (bench > 0) {
  const c = await frameData();
  draw(c);
  sync();
  const t0 = performance.now();
  for (let i = 0; i < bench; i++) { draw(c); sync(); }
  const dt = (performance.now() - t0) / bench;
  $("bench").textContent = `bench frames=${bench} ms_per_frame=${dt.toFixed(3)} fps=${(1000 / dt).toFixed(2)}`;
}
