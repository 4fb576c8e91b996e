"""The model API against `tt render`'s files and against the model's own reconstruction."""

import shutil

import numpy as np
import pytest

import tensortextures as tt

# (file, view, light, surface, size, interp): the same arguments tests/python.rs gave `tt render`.
REFERENCES = [
    ("plane.exr", (30, 45), (60, 200), None, None, None),
    ("plane_offaxis.exr", (0, 0), (75, 300), None, None, "barycentric"),
    ("sphere.exr", (20, 270), (45, 135), "sphere", (48, 40), None),
    ("cylinder.exr", (35, 10), (50, 60), "cylinder", (40, 48), "natural"),
]


def unit(theta, phi):
    t, p = np.radians(theta), np.radians(phi)
    return np.array([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)])


@pytest.fixture(scope="module")
def model(fixtures):
    return tt.load(fixtures / "m.safetensors")


@pytest.mark.parametrize("file,view,light,surface,size,interp", REFERENCES)
def test_render_equals_tt_render(fixtures, model, file, view, light, surface, size, interp):
    img = model.render(view=view, light=light, interp=interp, surface=surface, size=size)
    ref = tt.read_image(fixtures / file)  # tt's EXR decoder; alpha dropped
    c = model.channels
    assert img.dtype == np.float32
    assert img.shape[:2] == ref.shape[:2]
    assert img.shape[2] == c + (1 if surface else 0)
    assert np.abs(img[..., :c] - ref).max() <= 1e-6 * max(1.0, np.abs(ref).max())
    if surface:
        # The surface covers part of the frame (alpha 1), the background is 0.
        alpha = img[..., c]
        assert set(np.unique(alpha)) <= {0.0, 1.0} and 0 < alpha.mean() < 1
        assert np.all(img[alpha == 0][:, :c] == 0)


def test_eval_at_a_sampled_pair_and_texel_centre_is_the_reconstruction(model):
    modes = {m["name"]: m for m in model.modes}
    il, vw = modes["illum"], modes["view"]
    basis = model.basis.astype(np.float64)  # (H, W, C, R_illum, R_view)
    h, w = model.height, model.width
    rng = np.random.default_rng(1)
    for _ in range(8):
        i, j = rng.integers(len(il["directions"])), rng.integers(len(vw["directions"]))
        row, col = rng.integers(h), rng.integers(w)
        # Texel (col, row) is centred at u = (col + ½)/W, v = (H − row − ½)/H (v runs up the image).
        uv = np.array([[(col + 0.5) / w, (h - row - 0.5) / h]])
        wi, wo = unit(*il["directions"][i])[None], unit(*vw["directions"][j])[None]
        got = model.eval(uv, wi, wo, interp="barycentric")[0]
        # D̂[t, i, j] = T[t] ×₂ Û_illum[i] ×₃ Û_view[j] (eq. 7 inverted), computed here from the views.
        want = np.einsum("cab,a,b->c", basis[row, col], il["u"][i], vw["u"][j])
        assert np.allclose(got, want, rtol=1e-5, atol=1e-6), (i, j, row, col, got, want)
        # Tiling: a whole repeat away is the same texel; a non-unit direction is normalised.
        again = model.eval(uv + [[2.0, -3.0]], 3.0 * wi, 0.5 * wo, interp="barycentric")[0]
        assert np.array_equal(got, again)


def test_eval_is_bilinear_between_texel_centres_and_zero_below_the_horizon(model):
    h, w = model.height, model.width
    wi, wo = unit(40, 10)[None], unit(25, 200)[None]
    centre = lambda col, row: [(col + 0.5) / w, (h - row - 0.5) / h]  # noqa: E731
    uv = np.array([centre(3, 5), centre(4, 5), [4.0 / w, (h - 5.5) / h], [0.0, 1.0 - 2.5 / h]])
    n = len(uv)
    out = model.eval(uv, np.repeat(wi, n, 0), np.repeat(wo, n, 0))
    assert np.allclose(out[2], 0.5 * (out[0] + out[1]), atol=1e-6)
    # Wrapping at the border: u = 0 is halfway between the centres of the last column and the first.
    edge = model.eval(np.array([centre(w - 1, 2), centre(0, 2)]), np.repeat(wi, 2, 0), np.repeat(wo, 2, 0))
    assert np.allclose(out[3], 0.5 * (edge[0] + edge[1]), atol=1e-6)
    below = model.eval(uv[:2], np.array([[0.3, 0.1, -0.2], [0.0, 0.0, 1.0]]), np.array([[0, 0, 1.0], [1.0, 0, 0]]))
    assert np.all(below == 0)


def test_eval_matches_the_surface_render_of_a_plane(model):
    # A plane render seen from the top at the texture's resolution samples every texel centre with fixed local
    # directions: the pixels are eval's values there.
    h, w = model.height, model.width
    img = model.render(view=(0, 0), light=(50, 30), surface="plane", size=(w, h))
    rows, cols = np.mgrid[0:h, 0:w]
    uv = np.stack([(cols.ravel() + 0.5) / w, (h - rows.ravel() - 0.5) / h], axis=1)
    n = len(uv)
    got = model.eval(uv, np.repeat(unit(50, 30)[None], n, 0), np.repeat(unit(0, 0)[None], n, 0))
    assert np.abs(got.reshape(h, w, -1) - img[..., :-1]).max() < 1e-6


def test_linear_values(fixtures, model):
    uv = np.array([[0.3, 0.6]])
    wi, wo = unit(30, 0)[None], unit(10, 90)[None]
    stored = model.eval(uv, wi, wo)
    linear = model.eval(uv, wi, wo, linear=True)
    assert model.encoding == "unorm8" and not model.linearized
    c = np.clip(stored.astype(np.float64), 0, 1)
    srgb = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    assert np.allclose(linear, srgb, atol=1e-6)
    hdr = tt.load(fixtures / "h.safetensors")
    assert hdr.encoding == "float"
    assert np.array_equal(hdr.eval(uv, wi, wo), hdr.eval(uv, wi, wo, linear=True))


def test_views_are_read_only_and_share_the_model_memory(model):
    b = model.basis
    assert b.shape == (model.height, model.width, model.channels, 6, 12)
    assert not b.flags.writeable and not b.flags.owndata
    with pytest.raises(ValueError):
        b[0, 0, 0, 0, 0] = 1.0
    assert np.shares_memory(b, model.basis)  # the same memory each time: no copy
    m = model.modes[0]
    assert m["name"] == "illum" and m["u"].shape == (21, 6) and m["sigma"].shape == (21,)
    assert not m["u"].flags.writeable and not m["sigma"].flags.writeable
    # Û has orthonormal columns (the N-mode SVD's eigenvectors).
    assert np.allclose(m["u"].T @ m["u"], np.eye(6), atol=1e-8)
    assert m["directions"].shape == (21, 2) and np.all(m["directions"][:, 0] < 90)


def test_fit_compress_and_evaluate_give_the_cli_summaries(fixtures, tmp_path):
    s = tt.fit(fixtures / "set", tmp_path / "full.safetensors")
    assert {"illum_rank", "view_rank", "basis", "rel_error", "error_bound", "rms", "psnr", "timings"} <= set(s)
    assert (s["illum_rank"], s["view_rank"], s["basis"]) == (21, 37, 21 * 37)
    assert s["rel_error"] < 1e-3
    c = tt.compress(tmp_path / "full.safetensors", tmp_path / "small.safetensors", illum_rank=4, view_rank=9)
    assert (c["illum_rank"], c["view_rank"], c["basis"]) == (4, 9, 36)
    assert 0 < c["rel_error"] <= c["error_bound"] + 1e-9
    e = tt.evaluate(tmp_path / "small.safetensors", fixtures / "set-heldout", interp="barycentric")
    assert e["interp"] == "barycentric" and len(e["images"]) == 4 and e["psnr"] > 10
    p = tt.compress(tmp_path / "full.safetensors", tmp_path / "pca.safetensors", method="pca", basis=20)
    assert p["basis"] == 20
    with pytest.raises(ValueError, match="illum_rank"):
        tt.compress(tmp_path / "full.safetensors", tmp_path / "x.safetensors", illum_rank=0)
    with pytest.raises(ValueError, match="basis"):
        tt.compress(tmp_path / "full.safetensors", tmp_path / "x.safetensors", method="pca", basis=0)
    with pytest.raises(OSError, match="nope"):
        tt.fit(tmp_path / "nope", tmp_path / "x.safetensors")


def test_bad_input_raises_naming_the_argument(fixtures, model, tmp_path):
    with pytest.raises(FileNotFoundError, match="missing.safetensors"):
        tt.load(tmp_path / "missing.safetensors")
    bad = tmp_path / "truncated.safetensors"
    bad.write_bytes((fixtures / "m.safetensors").read_bytes()[:5000])
    with pytest.raises(OSError, match="truncated.safetensors"):
        tt.load(bad)
    flipped = tmp_path / "flipped.safetensors"
    data = bytearray((fixtures / "m.safetensors").read_bytes())
    data[-100] ^= 0xFF  # a basis value: the checksum catches it
    flipped.write_bytes(bytes(data))
    with pytest.raises(OSError, match="flipped.safetensors"):
        tt.load(flipped)
    shutil.copy(fixtures / "plane.exr", tmp_path / "image.safetensors")
    with pytest.raises(OSError, match="image.safetensors"):
        tt.load(tmp_path / "image.safetensors")
    uv, d = np.zeros((2, 2)), np.tile([0.0, 0.0, 1.0], (2, 1))
    with pytest.raises(ValueError, match="uv"):
        model.eval(np.zeros((2, 3)), d, d)
    with pytest.raises(ValueError, match="wi"):
        model.eval(uv, d[:1], d)
    with pytest.raises(ValueError, match="wo"):
        model.eval(uv, d, np.zeros(3))
    with pytest.raises(TypeError, match="wi"):
        model.eval(uv, np.array([["a", "b", "c"]] * 2), d)
    with pytest.raises(TypeError, match="uv"):
        model.eval([[object(), 1]], d[:1], d[:1])
    with pytest.raises(ValueError, match="wi"):
        model.eval(uv, np.array([[np.nan, 0, 1], [0, 0, 1]]), d)
    with pytest.raises(ValueError, match="wo"):
        model.eval(uv, d, np.zeros((2, 3)))
    with pytest.raises(ValueError, match="uv"):
        model.eval(np.array([[np.inf, 0], [0, 0]]), d, d)
    with pytest.raises(ValueError, match="interp"):
        model.eval(uv, d, d, interp="cubic")
    with pytest.raises(ValueError, match="view"):
        model.render(view=(95, 0), light=(10, 0))
    with pytest.raises(ValueError, match="light"):
        model.render(view=(10, 0), light=(float("nan"), 0))
    with pytest.raises(ValueError, match="surface"):
        model.render(view=(10, 0), light=(10, 0), surface="torus")
    with pytest.raises(ValueError, match="size"):
        model.render(view=(10, 0), light=(10, 0), surface="sphere", size=(0, 10))
    with pytest.raises(TypeError):
        model.render(view="30,45", light=(10, 0))
    # Non-contiguous and float32 input is accepted (converted), with the same values.
    wi = np.tile(unit(30, 60), (4, 1)).astype(np.float32)
    wo = np.tile(unit(20, 0), (4, 1))
    uvs = np.random.default_rng(0).random((4, 4))[:, ::2]
    assert np.allclose(model.eval(uvs, wi, wo), model.eval(np.ascontiguousarray(uvs), wi.astype(np.float64), wo))
