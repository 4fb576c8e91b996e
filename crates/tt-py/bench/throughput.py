"""Throughput of Model.eval against Model.render (tt render's frame function) in the same run, and the Mitsuba plane
scene (256², 16 spp, direct integrator, llvm_ad_rgb) per sample, next to a diffuse BSDF in the same scene.

    python crates/tt-py/bench/throughput.py MODEL [MODEL ...] [--mitsuba MODEL]

Prints one line per figure; docs/benchmarks.md quotes them."""

import sys
import time

import numpy as np

import tensortextures as tt


def unit(t, p):
    t, p = np.radians(t), np.radians(p)
    return np.array([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)])


def best(f, reps=3):
    out = []
    for _ in range(reps):
        t = time.perf_counter()
        f()
        out.append(time.perf_counter() - t)
    return min(out)


def eval_figures(path):
    m = tt.load(path)
    ranks = "x".join(str(x["u"].shape[1]) for x in m.modes)
    rng = np.random.default_rng(0)
    n = 1 << 18
    uv = rng.random((n, 2))
    view, light = (30, 45), (60, 200)
    wi1, wo1 = np.tile(unit(*light), (n, 1)), np.tile(unit(*view), (n, 1))
    # Random directions over the upper hemisphere (each query its own pair, as under an environment map).
    def hemi(k):
        d = rng.normal(size=(k, 3))
        d[:, 2] = np.abs(d[:, 2]) + 1e-3
        return d / np.linalg.norm(d, axis=1, keepdims=True)

    wi, wo = hemi(n), hemi(n)
    wo_fixed = np.tile(unit(*view), (n, 1))
    for interp in (None, "barycentric"):
        m.render(view=view, light=light, interp=interp)  # build the renderer (and cross-validate) once
        px = m.width * m.height
        t_render = best(lambda: m.render(view=view, light=light, interp=interp))
        t_same = best(lambda: m.eval(uv, wi1, wo1, interp=interp))
        t_light = best(lambda: m.eval(uv[: n // 8], wi[: n // 8], wo_fixed[: n // 8], interp=interp), reps=2) * 8
        t_rand = best(lambda: m.eval(uv[: n // 8], wi[: n // 8], wo[: n // 8], interp=interp), reps=2) * 8
        name = interp or "auto"
        print(
            f"{path} {m.width}x{m.height} ranks {ranks} interp {name}: render {px / t_render / 1e6:.2f} M px/s; "
            f"eval one pair {n / t_same / 1e6:.2f} M/s ({t_render / px * n / t_same:.2f}x render), "
            f"random light {n / t_light / 1e6:.3f} M/s, random pairs {n / t_rand / 1e6:.3f} M/s"
        )


def mitsuba_figures(path):
    import drjit as dr
    import mitsuba as mi

    mi.set_variant("llvm_ad_rgb")
    import tensortextures.mitsuba  # noqa: F401

    view, light = unit(30, 45), unit(50, 120)
    sensor = {
        "type": "orthographic",
        "to_world": mi.ScalarTransform4f().look_at(origin=list(3 * view), target=[0, 0, 0], up=[0, 1, 0]),
        "film": {"type": "hdrfilm", "width": 256, "height": 256, "rfilter": {"type": "box"}, "pixel_format": "rgb"},
        "sampler": {"type": "independent", "sample_count": 16},
    }

    def scene(bsdf):
        return mi.load_dict({
            "type": "scene", "integrator": {"type": "direct"}, "sensor": sensor,
            "light": {"type": "directional", "direction": list(-light), "irradiance": {"type": "rgb", "value": 1.0}},
            "rect": {"type": "rectangle", "bsdf": bsdf},
        })

    samples = 256 * 256 * 16
    for label, symbolic, bsdf in [
        ("diffuse (Mitsuba's own, symbolic calls)", True, {"type": "diffuse"}),
        ("diffuse (evaluated calls, as the tensortexture scenes run)", False, {"type": "diffuse"}),
        ("tensortexture auto", False, {"type": "tensortexture", "filename": path, "interp": "auto"}),
        ("tensortexture barycentric (the default)", False, {"type": "tensortexture", "filename": path}),
    ]:
        dr.set_flag(dr.JitFlag.SymbolicCalls, symbolic)
        dr.set_flag(dr.JitFlag.SymbolicLoops, symbolic)
        s = scene(bsdf)
        def go():
            img = mi.render(s, seed=1)
            dr.eval(img)
            dr.sync_thread()
        go()  # JIT compilation
        t = best(go)
        print(f"mitsuba plane 256x256 16spp llvm_ad_rgb {label}: {t:.2f} s, {samples / t / 1e6:.2f} M samples/s")


if __name__ == "__main__":
    args = sys.argv[1:]
    mts = None
    if "--mitsuba" in args:
        k = args.index("--mitsuba")
        mts = args[k + 1]
        args = args[:k] + args[k + 2:]
    for p in args:
        eval_figures(p)
    if mts:
        mitsuba_figures(mts)
