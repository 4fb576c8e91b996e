"""The Mitsuba 3 BSDF ``"tensortexture"``: a TensorTextures model on any mesh with texture coordinates.

``import tensortextures.mitsuba`` registers the plugin for the Mitsuba variant that is set (call
:func:`register` again after switching variants)::

    import mitsuba as mi
    mi.set_variant("llvm_ad_rgb")
    import tensortextures.mitsuba
    bsdf = {"type": "tensortexture", "filename": "coins.safetensors", "tile": 2.0}

Properties: ``filename`` (the model), ``tile`` (float, default 1: uv × tile) and ``interp`` (as ``tt render
--interp``; default ``barycentric``, the paper's blend: ``auto``, ``tt render``'s default, often resolves to the joint
``halfvector`` interpolant, whose weights cost over 10× as much per ray when every ray has its own light direction).

Its value is the measured BTF: lit by a ``directional`` emitter of irradiance E, a point seen along ω_o has radiance
E · BTF(uv, ω_i, ω_o) -- the measurement already holds the cosine, so ``eval`` returns the BTF value with no extra
cosine factor, and 0 when either direction is below the horizon. Texture coordinates follow Mitsuba's ``bitmap``
texture (texel row v·H, column u·W), so a model lines up with a bitmap of its images on the same mesh. Directions
are taken in Mitsuba's shading frame: the texture's +x along s = ∂p/∂u, its +y (up the image, towards row 0) along
−∂p/∂v. ``sample`` draws a cosine-weighted direction with the matching ``pdf``, so every integrator works.

A float (HDR) model is used as radiance as stored; an 8- or 16-bit model's sRGB-encoded values are linearised
first (a model fitted with ``--linearize`` is already linear). Values are cut at 0 (a truncated model can undershoot
slightly where the measurement is black).

In the JIT variants (``llvm_*``, ``cuda_*``) whole wavefronts are evaluated through :meth:`Model.eval` in one call:
registering turns Dr.Jit's symbolic calls and loops off (``dr.JitFlag.SymbolicCalls`` / ``SymbolicLoops``), so the
BSDF sees evaluated arrays. Only the RGB and mono variants are supported (the model's channels are RGB or grey).
"""

from __future__ import annotations

import numpy as np

import tensortextures as _tt

__all__ = ["register", "TensorTextureBSDF"]

TensorTextureBSDF = None  # the class of the variant registered last


def _prop(props, name, default):
    return props[name] if props.has_property(name) else default


def _rows(x, k):
    """A Mitsuba vector (scalar or evaluated JIT array) as an (N, k) numpy view of its memory (no copy where the
    array allows; :meth:`Model.eval` converts it to float64 rows in one pass)."""
    return np.asarray(x).reshape(k, -1).T


def _make_class(mi, dr):
    scalar = mi.variant().startswith("scalar")
    mono = "mono" in mi.variant()

    class _TensorTextureBSDF(mi.BSDF):
        """A TensorTextures model as a spatially varying BSDF (see the module docs)."""

        def __init__(self, props):
            mi.BSDF.__init__(self, props)
            if not props.has_property("filename"):
                raise ValueError("tensortexture: the property `filename` (the model file) is required")
            self.filename = str(props["filename"])
            self.model = _tt.load(self.filename)
            self.tile = float(_prop(props, "tile", 1.0))
            if not (np.isfinite(self.tile) and self.tile > 0):
                raise ValueError(f"tensortexture: `tile` must be a positive number, got {self.tile}")
            self.interp = str(_prop(props, "interp", "barycentric"))
            # Checked now, so a bad name fails at load time with the CLI's message.
            self.model.eval(np.zeros((0, 2)), np.zeros((0, 3)), np.zeros((0, 3)), interp=self.interp)
            if self.model.channels not in (1, 3):
                raise ValueError(f"tensortexture: {self.filename}: {self.model.channels} channels (expected 1 or 3)")
            flags = mi.BSDFFlags.DiffuseReflection | mi.BSDFFlags.FrontSide | mi.BSDFFlags.SpatiallyVarying
            self.m_components = [flags]
            self.m_flags = flags

        def _btf(self, si, wo, active):
            """BTF(uv, ω_i = wo (towards the light), ω_o = si.wi (towards the viewer)), linear, as a Color3f."""
            # The frame flip and the masks run as one Dr.Jit kernel; numpy only sees the finished arrays.
            # Texture +y is −∂p/∂v: flip the shading frame's t when it runs along ∂p/∂v.
            flip = dr.select(dr.dot(si.sh_frame.t, si.dp_dv) < 0, 1.0, -1.0)
            light = mi.Vector3f(wo.x, wo.y * flip, wo.z)
            view = mi.Vector3f(si.wi.x, si.wi.y * flip, si.wi.z)
            uv = mi.Point2f(si.uv.x, -si.uv.y)  # tt's v runs up the image; Mitsuba's row v·H counts from the top
            ok = active & dr.all(dr.isfinite(uv)) & dr.all(dr.isfinite(light)) & dr.all(dr.isfinite(view))
            ok &= dr.any(light != 0) & dr.any(view != 0)
            # Rows that are not evaluated get a light below the horizon (value 0) and finite, valid inputs.
            light = dr.select(ok, light, mi.Vector3f(0, 0, -1))
            view = dr.select(ok, view, mi.Vector3f(0, 0, 1))
            uv = dr.select(ok, uv, mi.Point2f(0, 0))
            if not scalar:
                dr.eval(uv, light, view)
            tuv = _rows(uv, 2)
            if self.tile != 1.0:
                tuv = tuv.astype(np.float64) * self.tile
            c = self.model.channels
            out = self.model.eval(tuv, _rows(light, 3), _rows(view, 3), interp=self.interp, linear=True)
            # Radiance is not negative: a truncated model's slight undershoots are cut at 0.
            np.maximum(out, 0, out=out)
            if mono:
                value = out.mean(axis=1) if c == 3 else out[:, 0]
                return mi.Color1f(value[0]) if scalar else mi.Color1f(value)
            if c == 1:
                out = np.repeat(out, 3, axis=1)
            if scalar:
                return mi.Color3f(float(out[0, 0]), float(out[0, 1]), float(out[0, 2]))
            return mi.Color3f(np.ascontiguousarray(out.T))

        def sample(self, ctx, si, sample1, sample2, active=True):
            cos_i = mi.Frame3f.cos_theta(si.wi)
            bs = mi.BSDFSample3f()
            bs.wo = mi.warp.square_to_cosine_hemisphere(sample2)
            bs.pdf = mi.warp.square_to_cosine_hemisphere_pdf(bs.wo)
            bs.eta = 1.0
            bs.sampled_type = mi.UInt32(+mi.BSDFFlags.DiffuseReflection)
            bs.sampled_component = mi.UInt32(0)
            active = active & (cos_i > 0) & (bs.pdf > 0)
            value = self._btf(si, bs.wo, active)
            weight = dr.select(active, value / dr.maximum(bs.pdf, 1e-12), 0.0)
            return (bs, weight)

        def eval(self, ctx, si, wo, active=True):
            active = active & (mi.Frame3f.cos_theta(si.wi) > 0) & (mi.Frame3f.cos_theta(wo) > 0)
            return dr.select(active, self._btf(si, wo, active), 0.0)

        def pdf(self, ctx, si, wo, active=True):
            pdf = mi.warp.square_to_cosine_hemisphere_pdf(wo)
            return dr.select(active & (mi.Frame3f.cos_theta(si.wi) > 0) & (mi.Frame3f.cos_theta(wo) > 0), pdf, 0.0)

        def eval_pdf(self, ctx, si, wo, active=True):
            return (self.eval(ctx, si, wo, active), self.pdf(ctx, si, wo, active))

        def traverse(self, callback):
            pass

        def to_string(self):
            return f"TensorTextureBSDF[filename={self.filename!r}, tile={self.tile}, interp={self.interp}]"

    return _TensorTextureBSDF


def register():
    """Registers the BSDF ``"tensortexture"`` for the Mitsuba variant that is set (``mi.set_variant`` first)."""
    global TensorTextureBSDF
    import drjit as dr
    import mitsuba as mi

    if mi.variant() is None:
        raise RuntimeError("tensortextures.mitsuba: set a Mitsuba variant first (mi.set_variant('scalar_rgb'))")
    if "spectral" in mi.variant() or "polarized" in mi.variant():
        raise RuntimeError(f"tensortextures.mitsuba: variant {mi.variant()} is not supported (use an rgb or mono one)")
    if not mi.variant().startswith("scalar"):
        # Evaluated (wavefront) calls and loops: the BSDF's arrays can then be handed to numpy.
        dr.set_flag(dr.JitFlag.SymbolicCalls, False)
        dr.set_flag(dr.JitFlag.SymbolicLoops, False)
    cls = _make_class(mi, dr)
    mi.register_bsdf("tensortexture", lambda props: cls(props))
    TensorTextureBSDF = cls
    return cls


try:
    import mitsuba as _mi

    if _mi.variant() is not None:
        register()
except ImportError:  # Mitsuba not installed: register() raises when called.
    pass
