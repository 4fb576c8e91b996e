"""TensorTextures (Vasilescu & Terzopoulos 2004) from Python.

A thin layer over the Rust crates of the ``tt`` tool:

* :func:`load` reads and validates a model file (memory-mapped); :class:`Model` exposes its basis and modes as
  read-only numpy views, renders it exactly as ``tt render`` does (:meth:`Model.render`) and evaluates the BTF at
  batches of texture coordinates and local light/view directions (:meth:`Model.eval`);
* :func:`fit`, :func:`compress` and :func:`evaluate` run ``tt fit``, ``tt compress`` and ``tt eval`` and return
  their ``--json`` summaries as dictionaries;
* ``import tensortextures.mitsuba`` registers the Mitsuba 3 BSDF ``"tensortexture"``.

Errors are exceptions with the CLI's messages: ``OSError`` (``FileNotFoundError``) for files, ``ValueError`` or
``TypeError`` for arguments.

>>> import tensortextures as tt                                      # doctest: +SKIP
>>> m = tt.load("coins.safetensors")                                 # doctest: +SKIP
>>> img = m.render(view=(30, 45), light=(60, 200))                   # doctest: +SKIP
"""

from ._native import Model, __version__, compress, evaluate, fit, load, read_image

__all__ = ["Model", "load", "fit", "compress", "evaluate", "read_image", "__version__"]
