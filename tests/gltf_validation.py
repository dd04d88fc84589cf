"""Checks of glTF files with npm tools, for the tests: the Khronos glTF validator (npm package
gltf-validator), and playback with three.js (the loader and animation mixer of ComfyUI's Preview 3D)."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
TOOLS = REPO_ROOT / "tests" / "tools"


def _node_tool_output(script: str, package: str, *arguments: str) -> dict:
    """Run tests/tools/`script` with Node.js and parse the JSON it prints."""
    if shutil.which("node") is None:
        pytest.fail("Node.js is not installed: the glTF checks need it (install Node.js 18+, then run `npm ci`).")
    if not (REPO_ROOT / "node_modules" / package).is_dir():
        pytest.fail(f"the npm package {package} is not installed: run `npm ci` in {REPO_ROOT} (package.json lists it).")
    completed = subprocess.run(
        ["node", str(TOOLS / script), *arguments], capture_output=True, text=True, cwd=REPO_ROOT, timeout=120
    )
    if completed.returncode != 0:
        pytest.fail(f"{script} failed on {arguments[0]}:\n{completed.stderr}")
    return json.loads(completed.stdout)


def validation_report(path: Path) -> dict:
    """The validator's report (its JSON) for a .glb or .gltf file; external URIs are read beside it."""
    return _node_tool_output("validate_gltf.mjs", "gltf-validator", str(path))


def three_playback(path: Path, seconds: list[float]) -> list[dict]:
    """Per time: the meshes three.js shows ("shown") and each one's strongest morph target index."""
    return _node_tool_output("play_gltf_three.mjs", "three", str(path), *map(str, seconds))["samples"]


def assert_valid_gltf(path: Path) -> dict:
    """Asserts the validator reports zero errors; returns the report."""
    report = validation_report(path)
    issues = report["issues"]
    errors = [m for m in issues["messages"] if m["severity"] == 0]
    assert issues["numErrors"] == 0, f"{path.name}: {issues['numErrors']} glTF errors: {json.dumps(errors, indent=1)}"
    return report
