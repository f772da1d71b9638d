"""The code base stays `ruff check` clean (rules in pyproject.toml)."""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import ROOT


def test_ruff_check_is_clean():
    # prefer the ruff installed beside this interpreter (the project's venv)
    ruff = shutil.which("ruff", path=str(Path(sys.executable).parent)) or shutil.which("ruff")
    if ruff is None:
        pytest.skip("ruff is not installed (pip install -e '.[test]')")
    dirs = [d for d in ("panto_casadi", "tests", "benchmarks", "examples") if (ROOT / d).exists()]
    p = subprocess.run([ruff, "check", *dirs], cwd=ROOT, capture_output=True, text=True)
    assert p.returncode == 0, p.stdout + p.stderr
