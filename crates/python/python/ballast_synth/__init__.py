"""ballast-synth from Python: generate synthetic railroad-ballast datasets, read them as numpy
arrays, evaluate detections, and (with the ``[torch]`` extra) train on them with PyTorch.

Everything here calls the same Rust library as the ``ballast-synth`` command line, so the same
config gives the same bytes from either, and errors carry the same message.
"""

from __future__ import annotations

import json
import math
import operator
import os
from typing import Any, Mapping, Optional, Sequence, SupportsIndex, Tuple, Union

import numpy as np

from . import _native
from ._native import BallastError
from .dataset import Dataset, Scene, image_root

__all__ = [
    "BallastError",
    "Dataset",
    "Scene",
    "__version__",
    "evaluate",
    "generate",
    "gradation",
    "image_root",
    "morph",
]

__version__: str = _native.__version__

PathLike = Union[str, "os.PathLike[str]"]


def generate(
    config: Union[None, PathLike, Mapping[str, Any]] = None,
    out: PathLike = "ballast-dataset",
    *,
    scenes: Optional[SupportsIndex] = None,
    seed: Optional[SupportsIndex] = None,
    fi: Union[None, Sequence[SupportsIndex], "np.ndarray[Any, Any]"] = None,
    resolution: Optional[SupportsIndex] = None,
    spp: Optional[SupportsIndex] = None,
    noise_threshold: Optional[float] = None,
    denoised: Optional[bool] = None,
    compact_meshes: Optional[bool] = None,
    shard: Optional[str] = None,
    shards: Optional[SupportsIndex] = None,
    threads: Optional[SupportsIndex] = None,
    progress: bool = True,
    finalize: bool = False,
) -> dict[str, Any]:
    """Generates (or resumes) the dataset ``out``, like ``ballast-synth generate``.

    ``config`` is a TOML file path, a dict with the TOML file's structure (relative paths in it
    resolve against the current directory), or ``None`` for the built-in defaults. ``scenes``
    (per gradation), ``seed``, ``fi`` (the paper's gradations by fouling index), ``resolution``,
    ``spp``, ``noise_threshold`` (adaptive sampling, ``render.noise_threshold``) and ``denoised``
    (a denoised copy ``rgb_<lighting>_denoised.png`` beside each raw image,
    ``outputs.denoised``) and ``compact_meshes`` (each library shape once, ``meshes/shape_<id>.ply``,
    posed by ``scene.json``, ``outputs.meshes = "compact"``) override the config as the CLI flags do; ``shard`` is ``"K/N"``, by default taken like the CLI's from a
    Slurm array task (``SLURM_ARRAY_TASK_ID`` / ``SLURM_ARRAY_TASK_COUNT``) or a Kubernetes
    Indexed Job (``JOB_COMPLETION_INDEX`` of ``shards``), else all scenes. ``threads`` sizes the worker pool once per
    process. ``progress`` prints one line per stage and scene on stderr, and one a minute during a long render (its share done and the time left). The GIL is released while the scenes are made.
    ``finalize=True`` only builds ``dataset.json``, ``coco/`` and ``report.html`` from the scenes
    on disk, with the dataset's own ``config.toml`` (a config or override given must match it).

    Returns the run report: the scene ids generated, skipped (already complete) and busy
    (another live process is on them: not done, so a scheduled task should check ``busy`` and
    fail, as the command line does with exit status 75), the per-gradation table once the
    dataset is finalized, and the seconds taken. Raises :class:`BallastError` with the CLI's message on bad input; the
    scenes completed before a failure stay on disk and a re-run resumes.
    """
    # Checked here so a bad count is a BallastError naming its keyword, not a conversion's
    # OverflowError or TypeError naming none. numpy integers are whole numbers too.
    fis: Optional[list[int]] = None
    if fi is not None:
        try:
            fis = [_whole_given("fi", v, 2**32) for v in fi]
        except BallastError:
            raise BallastError(f"fi={list(fi)!r}: each must be a whole fouling index, e.g. 7 or 39") from None
    kwargs: dict[str, Any] = {}
    if isinstance(config, Mapping):
        kwargs["config_json"] = json.dumps(_plain(config, "config dict"))
    elif config is not None:
        kwargs["config_path"] = os.fspath(config)
    report = _native.generate(
        os.fspath(out),
        scenes=_whole("scenes", scenes, 2**32),
        fi=fis,
        seed=_whole("seed", seed, 2**64),
        resolution=_whole("resolution", resolution, 2**32),
        spp=_whole("spp", spp, 2**32),
        noise_threshold=noise_threshold,
        denoised=denoised,
        compact_meshes=compact_meshes,
        shard=shard,
        shards=_whole("shards", shards, 2**32),
        threads=_whole("threads", threads, 2**64),
        progress=progress,
        finalize=finalize,
        **kwargs,
    )
    result: dict[str, Any] = json.loads(report)
    return result


def _whole(name: str, value: Any, top: int) -> Optional[int]:
    """``value`` as a Python int in ``0..top``, or ``None``; anything else is a
    :class:`BallastError` naming the keyword."""
    return None if value is None else _whole_given(name, value, top)


def _whole_given(name: str, value: Any, top: int) -> int:
    """:func:`_whole` of a value that is there."""
    try:
        if isinstance(value, bool):
            raise TypeError
        whole = operator.index(value)  # int, numpy integers; not floats or numpy bools
    except TypeError:
        whole = -1
    if not 0 <= whole < top:
        raise BallastError(f"{name}={value!r}: must be a whole number from 0 to {top - 1}")
    return whole


def _plain(value: Any, what: str, path: str = "") -> Any:
    """``value`` as plain JSON data: numpy scalars and arrays become numbers and lists, paths
    strings, tuples lists. A NaN, an infinity or any other type is a :class:`BallastError`
    naming ``what`` and the key path (``config dict: render.spp: ...``), as the Rust side names
    the path of a value of the wrong type."""

    def fail(why: str) -> BallastError:
        return BallastError(f"{what}: {path}: {why}" if path else f"{what}: {why}")

    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise fail(f"{value} is not a finite number")
        return float(value)
    if isinstance(value, Mapping):
        out = {}
        for k, v in value.items():
            if not isinstance(k, str):
                raise fail(f"key {k!r} is not a string")
            out[k] = _plain(v, what, f"{path}.{k}" if path else k)
        return out
    if isinstance(value, os.PathLike):
        return os.fsdecode(value)
    if hasattr(value, "dtype") and hasattr(value, "tolist"):  # a numpy scalar or array
        return _plain(value.tolist(), what, path)
    if isinstance(value, (list, tuple)):
        return [_plain(v, what, f"{path}[{i}]") for i, v in enumerate(value)]
    raise fail(f"a {type(value).__name__}, not a number, string, list or dict")


def morph(path: PathLike, unit: Optional[str] = None) -> dict[str, Any]:
    """Morphology of a mesh file (PLY, STL, OBJ): volume, area, equivalent diameter, Feret box
    a <= b <= c, flatness-elongation ratio, sphericity, angularity and convexity, the fields
    of ``ballast-synth morph --json``. A file whose header declares its unit (the meshes a
    dataset writes say metres) is read in it; any other in ``unit`` (mm, cm, m, in; default
    m). Lengths are reported in ``unit``, or where it is not given in the unit read in."""
    result: dict[str, Any] = json.loads(_native.morph(os.fspath(path), unit))
    return result


def gradation(name: str) -> dict[str, Any]:
    """A gradation: a preset (``fi7`` ... ``fi39``, ``arema4a``, ...), a fouled mix
    (``arema4a+fi25``) or a TOML file, with its sieve table and fouling indices."""
    result: dict[str, Any] = json.loads(_native.gradation(name))
    return result


def evaluate(
    gt: PathLike,
    dt: Union[PathLike, Sequence[Mapping[str, Any]]],
    iou_type: str = "segm",
    max_dets: Tuple[int, int, int] = (1, 10, 100),
    area_rng: Tuple[float, float] = (1024.0, 9216.0),
) -> dict[str, Any]:
    """COCO evaluation of detections against the ground-truth file ``gt``, equal to
    pycocotools' ``COCOeval``: ``stats`` is a dict in the order of ``COCOeval.stats`` (``AP``,
    ``AP50``, ``AP75``, ``APs``, ``APm``, ``APl``, then the recalls named by ``max_dets``:
    ``AR1``, ``AR10``, ``AR100`` by default, ``AR5`` for a limit of 5, ``ARs``, ``ARm``,
    ``ARl``), plus ``mAP``, ``mAR`` and ``F1``.

    ``dt`` is a results file or a list of results (pycocotools ``loadRes`` format, numpy
    values allowed; an error names the item, ``detections: [3].bbox: ...``); ``iou_type`` is
    ``"segm"`` or ``"bbox"``. The report's ``dt`` is the file, or ``None`` for a list."""
    if isinstance(dt, (str, os.PathLike)):
        text = _native.evaluate(os.fspath(gt), os.fspath(dt), iou_type, max_dets, area_rng)
    else:
        items = json.dumps(_plain(list(dt), "detections"))
        text = _native.evaluate(os.fspath(gt), None, iou_type, max_dets, area_rng, dt_json=items)
    result: dict[str, Any] = json.loads(text)
    # Pairs from the native side, so the dict keeps pycocotools' order.
    result["stats"] = dict(result["stats"])
    return result
