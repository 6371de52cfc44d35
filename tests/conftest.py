"""Shared test settings: one BLAS and one torch thread, as in every rollout process; and
`load_script`, for the tests of scripts that are not in the package (benchmarks/, examples/)."""

import importlib.util
import os
from pathlib import Path
from types import ModuleType

import pytest

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

REPO_ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def load_script():
    """`load_script("benchmarks/scaling.py")`: the script at that path of the checkout, imported
    as a module (its `if __name__ == "__main__"` part not run)."""
    def load(relative_path: str) -> ModuleType:
        path = REPO_ROOT / relative_path
        spec = importlib.util.spec_from_file_location(path.stem, path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return module
    return load
