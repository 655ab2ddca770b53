"""Fixtures of the Python package tests (run by tests/python/package.sh, from .ci/run).

BALLAST_CLI names the Rust binary whose bytes the Python API must reproduce. The tiny
datasets are made once per session: the first by Python, the second by the CLI from the same
config, the third (another seed) by Python from a dict, as the held-out test set.
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path
from typing import Dict

import pytest

import ballast_synth

# The CLI tests' tiny dataset, one file for both.
TINY = (Path(__file__).resolve().parents[2] / "fixtures" / "tiny.toml").read_text()


@pytest.fixture(scope="session")
def cli() -> Path:
    p = os.environ.get("BALLAST_CLI")
    assert p and Path(p).is_file(), "set BALLAST_CLI to the ballast-synth binary (tests/python/package.sh does)"
    return Path(p)


@pytest.fixture(scope="session")
def work(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("ballast")
    (d / "tiny.toml").write_text(TINY)
    return d


@pytest.fixture(scope="session")
def datasets(work: Path, cli: Path) -> Dict[str, Path]:
    """``py``: Python from the TOML file; ``cli``: the binary, same file; ``held_out``: Python
    from the same config as a dict with seed 4."""
    import tomllib

    py = work / "py"
    ballast_synth.generate(work / "tiny.toml", out=py, threads=2, progress=False)
    c = work / "cli"
    subprocess.run(
        [str(cli), "generate", "--config", str(work / "tiny.toml"), "--out", str(c), "--threads", "2"],
        check=True,
        capture_output=True,
    )
    held = work / "held_out"
    ballast_synth.generate(tomllib.loads(TINY), out=held, seed=4, threads=2, progress=False)
    return {"py": py, "cli": c, "held_out": held}
