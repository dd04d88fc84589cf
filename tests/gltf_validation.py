"""Runs the Khronos glTF validator (npm package gltf-validator) on a file, for the tests."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
VALIDATOR_SCRIPT = REPO_ROOT / "tests" / "tools" / "validate_gltf.mjs"


def validation_report(path: Path) -> dict:
    """The validator's report (its JSON) for a .glb or .gltf file; external URIs are read beside it."""
    if shutil.which("node") is None:
        pytest.fail("Node.js is not installed: the glTF validator needs it (install Node.js 18+, then run `npm ci`).")
    if not (REPO_ROOT / "node_modules" / "gltf-validator").is_dir():
        pytest.fail(f"the glTF validator is not installed: run `npm ci` in {REPO_ROOT} (package.json lists it).")
    completed = subprocess.run(
        ["node", str(VALIDATOR_SCRIPT), str(path)], capture_output=True, text=True, cwd=REPO_ROOT, timeout=120
    )
    if completed.returncode != 0:
        pytest.fail(f"the glTF validator failed on {path}:\n{completed.stderr}")
    return json.loads(completed.stdout)


def assert_valid_gltf(path: Path) -> dict:
    """Asserts the validator reports zero errors; returns the report."""
    report = validation_report(path)
    issues = report["issues"]
    errors = [m for m in issues["messages"] if m["severity"] == 0]
    assert issues["numErrors"] == 0, f"{path.name}: {issues['numErrors']} glTF errors: {json.dumps(errors, indent=1)}"
    return report
