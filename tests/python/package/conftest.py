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

# Small enough for a debug-profile build on 2 cores: two sparse scenes of 30-40 rocks, 96 px,
# 2 spp, three lightings (six images).
TINY = """
seed = 3
gradations = ["fi7", "fi39"]
scenes_per_gradation = 1

[library]
count = 12
seed = 5

[pile]
layout = "sparse"
count_min = 30
count_max = 40
container_m = [0.3, 0.3]

[render]
resolution = 96
spp = 2
lightings = ["sun", "overcast", "sun"]

[annotate]
min_pixels = 10
pointcloud_points = 20000
oblique_views = 2
oblique_resolution = 64
heightmap_resolution = 64
"""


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
