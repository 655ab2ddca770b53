"""Type stubs of the native module (crates/python/src/lib.rs)."""

import os
import pathlib
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

__all__ = [
    "BallastError",
    "__version__",
    "decode_masks",
    "evaluate",
    "generate",
    "gradation",
    "image_root",
    "morph",
    "pose_mesh",
    "read_exr",
    "read_gray16",
    "read_mesh",
    "read_pointcloud",
    "read_rgb",
    "read_rgb_exr",
    "run_cli",
]

__version__: str

class BallastError(Exception):
    """An error of ballast-synth: one line naming the file, key or value at fault."""

def run_cli(argv: Sequence[str]) -> int: ...
def generate(
    out: str,
    config_path: Optional[str] = ...,
    config_json: Optional[str] = ...,
    base: Optional[str] = ...,
    scenes: Optional[int] = ...,
    fi: Optional[List[int]] = ...,
    seed: Optional[int] = ...,
    resolution: Optional[int] = ...,
    spp: Optional[int] = ...,
    noise_threshold: Optional[float] = ...,
    denoised: Optional[bool] = ...,
    compact_meshes: Optional[bool] = ...,
    shard: Optional[str] = ...,
    shards: Optional[int] = ...,
    threads: Optional[int] = ...,
    progress: bool = ...,
    finalize: bool = ...,
) -> str: ...
def morph(path: str, unit: Optional[str] = ...) -> str: ...
def gradation(name: str, base: Optional[str] = ...) -> str: ...
def evaluate(
    gt: str,
    dt: Optional[str] = ...,
    iou_type: str = ...,
    max_dets: Tuple[int, int, int] = ...,
    area_rng: Tuple[float, float] = ...,
    dt_json: Optional[str] = ...,
) -> str: ...
def read_rgb(path: str) -> np.ndarray: ...
def read_gray16(path: str) -> np.ndarray: ...
def read_exr(path: str) -> np.ndarray: ...
def read_rgb_exr(path: str) -> np.ndarray: ...
def read_pointcloud(path: str) -> Dict[str, np.ndarray]: ...
def read_mesh(path: str) -> Tuple[np.ndarray, np.ndarray]: ...
def pose_mesh(path: str, particle_json: str) -> Tuple[np.ndarray, np.ndarray]: ...
def decode_masks(segmentations_json: str, width: int, height: int) -> np.ndarray: ...
def image_root(coco_file: Union[str, "os.PathLike[str]"]) -> "pathlib.Path": ...
