"""Generate a small dataset from Python, read it as numpy arrays and load it into PyTorch.

    python crates/python/examples/quickstart.py target/quickstart
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import torch

import ballast_synth
from ballast_synth.torch import BallastDetection, collate


def main(out: Path) -> None:
    config = {
        "gradations": ["fi7", "fi39"],
        "render": {"resolution": 128, "spp": 4, "lightings": ["sun", "overcast"]},
    }
    try:
        report = ballast_synth.generate(config, out=out, threads=2)
    except ballast_synth.BallastError as e:
        sys.exit(f"error: {e}")
    print(f"{len(report['generated'])} scenes generated, {len(report['skipped'])} already there")

    data = ballast_synth.Dataset(out)
    scene = data[0]
    rgb: np.ndarray = scene.rgb("sun")
    ids: np.ndarray = scene.instance
    cloud = scene.pointcloud
    print(scene.id, rgb.shape, int(ids.max()), "particles visible;", len(cloud), "points")
    print("fouling index", scene.meta["summary"]["realised_fi_9_5"])

    loader = torch.utils.data.DataLoader(BallastDetection(out), batch_size=2, num_workers=2, collate_fn=collate)
    images, targets = next(iter(loader))
    print(len(images), "images;", [int(t["masks"].shape[0]) for t in targets], "masks")


if __name__ == "__main__":
    main(Path(sys.argv[1] if len(sys.argv) > 1 else "ballast-quickstart"))
