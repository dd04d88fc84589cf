import os
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]


def _assets_dir() -> Path:
    return Path(os.environ.get("TEX4D_ASSETS", REPO_ROOT.parent / "shared" / "assets"))


@pytest.fixture(scope="session")
def assets_dir() -> Path:
    """The shared animated test meshes (never copied into the repository)."""
    path = _assets_dir()
    if not (path / "Fox.glb").is_file():
        pytest.skip(f"shared test assets not found at {path} (set TEX4D_ASSETS)")
    return path


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return REPO_ROOT
