"""The Mitsuba 3 BSDF against `tt render`: a rectangle with the BSDF under a directional light of irradiance 1, seen
by an orthographic camera, equals the same rectangle as an area emitter whose radiance is a bitmap of `tt render`'s
EXR for those directions; in scalar_rgb and llvm_ad_rgb."""

import subprocess
import sys
import textwrap

import pytest

mi = pytest.importorskip("mitsuba")

# The scene of tests/python.rs (MITSUBA_VIEW, MITSUBA_LIGHT); the reference EXR is in the texture frame.
SCENE = textwrap.dedent(
    """
    import sys, numpy as np, mitsuba as mi
    variant, fixtures, res, spp, interp = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), sys.argv[5]
    mi.set_variant(variant)
    import tensortextures.mitsuba

    def unit(t, p):
        t, p = np.radians(t), np.radians(p)
        return [float(np.sin(t) * np.cos(p)), float(np.sin(t) * np.sin(p)), float(np.cos(t))]

    view, light = unit(30, 45), unit(50, 120)
    sensor = {
        "type": "orthographic",
        "to_world": mi.ScalarTransform4f().look_at(origin=[3 * x for x in view], target=[0, 0, 0], up=[0, 1, 0]),
        "film": {"type": "hdrfilm", "width": res, "height": res, "rfilter": {"type": "box"}, "pixel_format": "rgb"},
        "sampler": {"type": "independent", "sample_count": spp},
    }
    bsdf = mi.load_dict({
        "type": "scene", "integrator": {"type": "direct"}, "sensor": sensor,
        "light": {"type": "directional", "direction": [-x for x in light], "irradiance": {"type": "rgb", "value": 1.0}},
        "rect": {"type": "rectangle", "bsdf": {"type": "tensortexture", "filename": fixtures + "/h.safetensors",
                                                  **({"interp": interp} if interp != "default" else {})}},
    })
    emitter = mi.load_dict({
        "type": "scene", "integrator": {"type": "direct"}, "sensor": sensor,
        "rect": {"type": "rectangle", "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": 0.0}},
                 "emitter": {"type": "area", "radiance": {"type": "bitmap", "filename": fixtures + "/mitsuba_ref_"
                                                              + ("barycentric" if interp == "default" else interp) + ".exr"}}},
    })
    a, b = np.array(mi.render(bsdf)), np.array(mi.render(emitter))
    mse = float(np.mean((a - b) ** 2))
    print("RESULT", 10 * np.log10(float(b.max()) ** 2 / max(mse, 1e-30)), float(a.mean()), float(b.mean()))
    """
)


def run_scene(fixtures, variant, res, spp, interp):
    # A process per variant: a Mitsuba variant and its registered plugins are process-wide.
    p = subprocess.run(
        [sys.executable, "-c", SCENE, variant, str(fixtures), str(res), str(spp), interp], capture_output=True, text=True
    )
    line = [l[l.index("RESULT"):] for l in p.stdout.splitlines() if "RESULT" in l]  # Mitsuba logs on stdout too
    if p.returncode != 0 or not line:
        return None, (p.stdout + p.stderr)[-3000:]
    psnr, mean_a, mean_b = map(float, line[0].split()[1:])
    return (psnr, mean_a, mean_b), ""


@pytest.mark.parametrize(
    "variant,res,spp,interp",
    [("scalar_rgb", 24, 2, "default"), ("llvm_ad_rgb", 64, 16, "default"), ("llvm_ad_rgb", 32, 4, "auto")],
)
def test_bsdf_matches_an_emitter_of_tt_render(fixtures, variant, res, spp, interp):
    if variant not in mi.variants():
        pytest.skip(f"Mitsuba has no {variant}")
    got, err = run_scene(fixtures, variant, res, spp, interp)
    if got is None and variant.startswith("llvm") and "LLVM" in err:
        pytest.skip(f"Dr.Jit's LLVM backend is not available (install libllvm, set DRJIT_LIBLLVM_PATH): {err[-300:]}")
    assert got is not None, err
    psnr, mean_a, mean_b = got
    assert mean_b > 0.05, "the reference scene is black"
    assert psnr >= 35, f"{variant}: PSNR {psnr:.1f} dB (BSDF mean {mean_a}, emitter mean {mean_b})"


SAMPLING = textwrap.dedent(
    """
    import sys, numpy as np, mitsuba as mi
    mi.set_variant(sys.argv[1])
    import tensortextures.mitsuba

    def scene(emitter_samples, bsdf_samples):
        return mi.load_dict({
            "type": "scene",
            "integrator": {"type": "direct", "emitter_samples": emitter_samples, "bsdf_samples": bsdf_samples},
            "sensor": {"type": "orthographic", "film": {"type": "hdrfilm", "width": 16, "height": 16},
                       "to_world": mi.ScalarTransform4f().look_at(origin=[0.5, 0.3, 3], target=[0, 0, 0], up=[0, 1, 0]),
                       "sampler": {"type": "independent", "sample_count": 256}},
            "env": {"type": "constant", "radiance": {"type": "rgb", "value": 1.0}},
            "rect": {"type": "rectangle", "bsdf": {"type": "tensortexture", "filename": sys.argv[2] + "/h.safetensors",
                                                    "interp": "barycentric"}},
        })
    a = np.array(mi.render(scene(1, 0))).mean()
    b = np.array(mi.render(scene(0, 1))).mean()
    print("RESULT", a, b)
    """
)


def test_sample_and_pdf_agree_with_eval():
    """Under a constant environment, light sampling (eval) and BSDF sampling (sample, pdf) estimate one integral."""
    variant = "llvm_ad_rgb" if "llvm_ad_rgb" in mi.variants() else "scalar_rgb"
    import os

    fixtures = os.environ.get("TT_PY_FIXTURES")
    if not fixtures:
        pytest.skip("TT_PY_FIXTURES is not set")
    p = subprocess.run([sys.executable, "-c", SAMPLING, variant, fixtures], capture_output=True, text=True)
    line = [l[l.index("RESULT"):] for l in p.stdout.splitlines() if "RESULT" in l]  # Mitsuba logs on stdout too
    if not line and "LLVM" in p.stderr:
        pytest.skip("Dr.Jit's LLVM backend is not available")
    assert line, (p.stdout + p.stderr)[-3000:]
    a, b = map(float, line[0].split()[1:])
    assert a > 0.01 and abs(a - b) <= 0.03 * a, (a, b)
