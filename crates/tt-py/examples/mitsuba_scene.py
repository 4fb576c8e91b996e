"""A `tt synth` model in Mitsuba 3: a plane and a sphere under an environment map (path tracing), side by side.

    tt synth coins coins --res 128 --format exr && tt fit coins -o coins.safetensors --illum-rank 11 --view-rank 37
    python crates/tt-py/examples/mitsuba_scene.py coins.safetensors out.png
"""

import sys

import mitsuba as mi
import numpy as np

mi.set_variant("llvm_ad_rgb" if "llvm_ad_rgb" in mi.variants() else "scalar_rgb")
import tensortextures.mitsuba  # noqa: E402,F401  (registers the "tensortexture" BSDF)

model, out = sys.argv[1], sys.argv[2]
# A sky: bright sun-ward band over a blue gradient, as a small latitude-longitude EXR.
h, w = 64, 128
theta = (np.arange(h)[:, None] + 0.5) / h * np.pi
phi = (np.arange(w)[None, :] + 0.5) / w * 2 * np.pi
sky = np.stack([0.4 + 0.3 * np.cos(theta), 0.5 + 0.3 * np.cos(theta), 0.9 + 0.1 * np.cos(theta)], -1) * np.ones((h, w, 1))
sun = np.exp(-((theta - 0.8) ** 2 + (np.angle(np.exp(1j * (phi - 1.0)))) ** 2) / 0.02)[..., None]
mi.Bitmap((0.25 * sky + 4 * sun).astype(np.float32)).write("sky.exr")

bsdf = {"type": "tensortexture", "filename": model, "tile": 2.0, "interp": "barycentric"}
scene = mi.load_dict({
    "type": "scene",
    "integrator": {"type": "path", "max_depth": 3},
    "sensor": {
        "type": "perspective", "fov": 40,
        "to_world": mi.ScalarTransform4f().look_at(origin=[0, -6.5, 4.2], target=[0, 0, 0.4], up=[0, 0, 1]),
        "film": {"type": "hdrfilm", "width": 384, "height": 256},
        "sampler": {"type": "independent", "sample_count": 32},
    },
    "sky": {"type": "envmap", "filename": "sky.exr", "to_world": mi.ScalarTransform4f().rotate([1, 0, 0], 90)},
    "plane": {"type": "rectangle", "bsdf": bsdf, "to_world": mi.ScalarTransform4f().scale([3.2, 2.2, 1])},
    "ball": {"type": "sphere", "center": [0.0, 0.0, 1.0], "radius": 1.0, "bsdf": bsdf},
})
img = mi.render(scene)
mi.util.write_bitmap(out, img)
print("wrote", out)
