"""Fixtures of the Python tests: the folder written by tests/python.rs (`cargo test -p tt-py --release`), named by
$TT_PY_FIXTURES: a synthetic coins set (`set/`, 24², with held-out images in `set-heldout/`), an 8-bit model
`m.safetensors` (6 × 12), a float model `h.safetensors` (32², 8 × 16) and `tt render`'s EXRs of them."""

import os
from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def fixtures() -> Path:
    d = os.environ.get("TT_PY_FIXTURES")
    if not d:
        pytest.skip("TT_PY_FIXTURES is not set: run these tests through `cargo test -p tt-py --release`")
    return Path(d)
