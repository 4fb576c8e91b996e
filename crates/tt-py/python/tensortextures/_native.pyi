"""Type stubs of the native module (crates/tt-py/src/lib.rs)."""

from os import PathLike
from typing import Any, Optional, Sequence, Tuple, TypedDict, Union

import numpy as np
import numpy.typing as npt

_Path = Union[str, PathLike]
_Angles = Tuple[float, float]

__version__: str

class ModeInfo(TypedDict):
    name: str
    directions: npt.NDArray[np.float64]  # (n, 2): θ, φ in degrees
    u: npt.NDArray[np.float64]  # (n, rank), read-only view of Û
    sigma: npt.NDArray[np.float64]  # (rank,), read-only view of σ
    merges: list[str]

class Model:
    """A TensorTextures (or PCA) model loaded from a file; the basis stays memory-mapped."""

    @property
    def path(self) -> str: ...
    @property
    def width(self) -> int: ...
    @property
    def height(self) -> int: ...
    @property
    def channels(self) -> int: ...
    @property
    def encoding(self) -> str:
        """``unorm8``, ``unorm16`` (sRGB-encoded values in [0, 1]) or ``float`` (linear HDR)."""
    @property
    def linearized(self) -> bool: ...
    @property
    def basis(self) -> npt.NDArray[Union[np.float32, np.float16]]:
        """Read-only view (no copy) of T: (H, W, C, R₁, R₂) in the model's mode order (one rank for PCA)."""
    @property
    def modes(self) -> list[ModeInfo]: ...
    def render(
        self,
        view: _Angles,
        light: _Angles,
        interp: Optional[str] = None,
        surface: Optional[str] = None,
        size: Optional[Tuple[int, int]] = None,
        tile: float = 1.0,
    ) -> npt.NDArray[np.float32]:
        """``tt render``: H × W × C float32 (alpha last on a surface), the values ``tt render`` writes to EXR.

        ``view``/``light`` are (θ, φ) in degrees; ``surface`` is plane, sphere or cylinder (None: the texture);
        ``size`` is (width, height) of a surface render (default 256 × 256)."""
    def eval(
        self,
        uv: npt.ArrayLike,
        wi: npt.ArrayLike,
        wo: npt.ArrayLike,
        interp: Optional[str] = None,
        linear: bool = False,
    ) -> npt.NDArray[np.float32]:
        """The BTF at N points: ``uv`` (N, 2) in texture repeats (u along the columns, v up the image, tiled),
        ``wi``/``wo`` (N, 3) local light/view directions (+x along the columns, +y up the image, +z the normal).
        Returns (N, C) float32: the stored values, or linear radiance with ``linear``; 0 below the horizon."""

def load(path: _Path) -> Model:
    """Loads and validates a model file (memory-mapped), as ``tt`` does."""

def fit(
    folder: _Path,
    output: _Path,
    illum_rank: Optional[int] = None,
    view_rank: Optional[int] = None,
    max_iter: Optional[int] = None,
    tol: Optional[float] = None,
    linearize: bool = False,
    f16: bool = False,
    method: str = "tensortextures",
    basis: Optional[int] = None,
    cache_dir: Optional[_Path] = None,
    memory: Optional[str] = None,
    progress: bool = False,
) -> dict[str, Any]:
    """``tt fit FOLDER -o OUTPUT``; returns the ``--json`` summary. ``memory`` is ``tt --memory``'s budget ("2G");
    by default the machine's available memory."""

def compress(
    model: _Path,
    output: _Path,
    illum_rank: Optional[int] = None,
    view_rank: Optional[int] = None,
    max_iter: Optional[int] = None,
    tol: Optional[float] = None,
    f16: bool = False,
    method: str = "tensortextures",
    basis: Optional[int] = None,
    report: Optional[_Path] = None,
    heldout: Optional[_Path] = None,
    interp: Optional[str] = None,
    memory: Optional[str] = None,
    progress: bool = False,
) -> dict[str, Any]:
    """``tt compress MODEL -o OUTPUT``; returns the ``--json`` summary (``memory`` as for :func:`fit`)."""

def evaluate(
    model: _Path, folder: _Path, interp: Optional[str] = None, memory: Optional[str] = None, progress: bool = False
) -> dict[str, Any]:
    """``tt eval MODEL FOLDER``; returns the ``--json`` summary (``memory`` as for :func:`fit`)."""

def read_image(path: _Path) -> npt.NDArray[np.float32]:
    """An image as ``tt`` decodes it (alpha dropped): H × W × C float32."""
