"""Reading a generated dataset folder as numpy arrays (``Dataset(root)``)."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Dict, Iterator, List, Optional, Tuple, Union

import numpy as np

from . import _native
from ._native import BallastError

#: The fields of a fused point cloud (``pointcloud.ply``), in file order.
POINT_DTYPE = np.dtype(
    [
        ("x", "<f4"),
        ("y", "<f4"),
        ("z", "<f4"),
        ("red", "u1"),
        ("green", "u1"),
        ("blue", "u1"),
        ("nx", "<f4"),
        ("ny", "<f4"),
        ("nz", "<f4"),
        ("particle_id", "<i4"),
    ]
)


def _read_json(path: Path) -> Any:
    try:
        with open(path, encoding="utf-8") as f:
            return json.load(f)
    except OSError as e:
        raise BallastError(f"{path}: {e.strerror}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise BallastError(f"{path}: {e}") from None


def _what(e: Exception) -> str:
    """A malformed record's fault in a few words: a missing key is named as one."""
    return f"no key {e}" if isinstance(e, KeyError) else str(e)


def _annotations_by_image(coco: Any, path: Path) -> Dict[int, List[Dict[str, Any]]]:
    """A COCO file's annotations grouped by ``image_id``, after checking the file has the
    shape of one (``images`` a list, ``annotations`` records with ``image_id``); a file that
    does not is a :class:`BallastError` naming ``path``."""
    by_image: Dict[int, List[Dict[str, Any]]] = {}
    try:
        if not isinstance(coco.get("images"), list):
            raise KeyError("images")
        for a in coco["annotations"]:
            by_image.setdefault(int(a["image_id"]), []).append(a)
    except (KeyError, TypeError, ValueError, AttributeError) as e:
        raise BallastError(f"{path}: not a COCO instance file ({_what(e)})") from None
    return by_image


def image_root(coco_file: Union[str, "os.PathLike[str]"]) -> Path:
    """The folder the ``file_name``s of a COCO file are relative to: a dataset's
    ``coco/annotations.json`` names images from the dataset folder (``scenes/<id>/rgb_sun.png``,
    no ``..``); any other COCO file from its own folder. Give this folder to Detectron2,
    MMDetection or FiftyOne as the image root."""
    return Path(_native.image_root(os.fspath(coco_file)))


class Scene:
    """One scene folder: its images under each lighting and its exact labels."""

    def __init__(self, dataset: "Dataset", scene_id: str) -> None:
        self.dataset = dataset
        #: The scene id, e.g. ``s00000-fi7``.
        self.id = scene_id
        #: The scene folder.
        self.dir = dataset.root / "scenes" / scene_id

    def __repr__(self) -> str:
        return f"Scene({self.id!r})"

    @property
    def meta(self) -> Dict[str, Any]:
        """``scene.json``: summary, recipe, pile, particles with poses and morphology, PSD."""
        meta: Dict[str, Any] = _read_json(self.dir / "scene.json")
        return meta

    @property
    def images(self) -> List[Dict[str, Any]]:
        """The COCO image records of this scene's top view, one per lighting (a camera path's
        frames are images of their own: :attr:`frames`, and ``frame=`` below)."""
        return self._records(None)

    @property
    def frames(self) -> List[int]:
        """The camera-path frame indices (``[render.trajectory]``), empty without a path."""
        records = self.dataset.coco["images"]
        return sorted({int(im["frame"]) for im in records if im.get("scene") == self.id and "frame" in im})

    @property
    def lightings(self) -> List[str]:
        """The lighting names, in the order of the COCO images (e.g. ``sun``, ``overcast``)."""
        return [str(im["lighting"]) for im in self.images]

    def _records(self, frame: Optional[int]) -> List[Dict[str, Any]]:
        """The COCO image records of the top view (``frame`` None) or of path frame ``frame``."""
        if frame is not None and (not isinstance(frame, int) or isinstance(frame, bool)):
            raise BallastError(f"scene {self.id}: frame={frame!r} must be a frame index (an int)")
        return [
            im
            for im in self.dataset.coco["images"]
            if im.get("scene") == self.id and (None if "frame" not in im else int(im["frame"])) == frame
        ]

    def _image(self, lighting: Optional[str], frame: Optional[int]) -> Dict[str, Any]:
        records = self._records(frame)
        if not records:
            raise BallastError(f"scene {self.id}: no path frame {frame} (has frames {self.frames})")
        name = lighting if lighting is not None else str(records[0]["lighting"])
        for im in records:
            if im["lighting"] == name:
                return im
        raise BallastError(
            f"scene {self.id}: no image under lighting '{name}' (has {[str(im['lighting']) for im in records]})"
        )

    def rgb(self, lighting: Optional[str] = None, denoised: bool = False, frame: Optional[int] = None) -> np.ndarray:
        """The 8-bit sRGB image under ``lighting`` (default: the first), ``(H, W, 3)`` uint8, of
        the top view or of path frame ``frame``; with ``denoised`` its denoised copy
        (``rgb_<lighting>_denoised.png``, ``_frame<kkk>`` last for a frame, written when the
        dataset was generated with ``outputs.denoised``)."""
        im = self._image(lighting, frame)
        name, suffix = str(im["lighting"]), "" if frame is None else f"_frame{frame:03}"
        if not denoised:
            return _native.read_rgb(str(self.dataset.root / str(im["file_name"])))
        path = self.dir / f"rgb_{name}_denoised{suffix}.png"
        if not path.is_file():
            raise BallastError(
                f"scene {self.id}: no denoised copy of the '{name}' image ({path.name}); "
                "generate with outputs.denoised = true (--denoised, denoised=True)"
            )
        return _native.read_rgb(str(path))

    @property
    def instance(self) -> np.ndarray:
        """Particle id of every pixel (0: fines, floor), ``(H, W)`` uint16."""
        return _native.read_gray16(str(self.dir / "instance.png"))

    @property
    def depth(self) -> np.ndarray:
        """Camera-space depth in metres, ``(H, W)`` float32 (inf where nothing was hit)."""
        return _native.read_exr(str(self.dir / "depth.exr"))

    @property
    def heightmap(self) -> np.ndarray:
        """Height above the floor in metres on the heightmap camera's grid, float32."""
        return _native.read_exr(str(self.dir / "heightmap.exr"))

    @property
    def pointcloud(self) -> np.ndarray:
        """The fused point cloud as a structured array with the fields of :data:`POINT_DTYPE`."""
        cols = _native.read_pointcloud(str(self.dir / "pointcloud.ply"))
        n = len(cols["particle_id"])
        out = np.zeros(n, dtype=POINT_DTYPE)
        for i, k in enumerate(("x", "y", "z")):
            out[k] = cols["xyz"][:, i]
        for i, k in enumerate(("red", "green", "blue")):
            out[k] = cols["rgb"][:, i]
        for i, k in enumerate(("nx", "ny", "nz")):
            out[k] = cols["normal"][:, i]
        out["particle_id"] = cols["particle_id"]
        return out

    def mesh(self, particle_id: int) -> Tuple[np.ndarray, np.ndarray]:
        """The world mesh of a labelled particle (one in the masks or the point cloud) in
        metres: ``(vertices, faces)``, ``(N, 3)`` float64 and ``(M, 3)`` uint32. A dataset
        with compact meshes (``outputs.meshes = "compact"``) stores each library shape once;
        the particle's pose in ``scene.json`` is applied to it here:
        ``rotation * (scale * v) + translation``, the rotation a unit quaternion ``[x, y, z, w]``."""
        if not isinstance(particle_id, int) or isinstance(particle_id, bool) or particle_id < 1:
            raise BallastError(f"scene {self.id}: particle_id={particle_id!r} must be a particle id (an int from 1)")
        world = self.dir / "meshes" / f"particle_{particle_id:05d}.ply"
        if world.is_file():
            return _native.read_mesh(str(world))
        pose = next((p for p in self.meta["particles"] if p.get("id") == particle_id), None)
        if pose is None:
            raise BallastError(f"scene {self.id}: no particle {particle_id} in {self.dir / 'scene.json'}")
        shape = self.dir / "meshes" / f"shape_{int(pose['shape']):05d}.ply"
        if not shape.is_file():
            raise BallastError(
                f"scene {self.id}: particle {particle_id} has no mesh ({world.name} or {shape.name}): "
                "only labelled particles have one"
            )
        local, faces = _native.read_mesh(str(shape))
        v = local * float(pose["scale"])
        q = np.asarray(pose["rotation"], dtype=np.float64)
        # v' = v + w t + q_vec x t with t = 2 q_vec x v, as Particle::to_world.
        t = 2.0 * np.cross(q[:3], v)
        v = v + q[3] * t + np.cross(q[:3], t)
        return v + np.asarray(pose["translation"], dtype=np.float64), faces

    @property
    def camera(self) -> Dict[str, Any]:
        """The top-down camera of the images (``camera.json``: intrinsics, pose, projection)."""
        cam: Dict[str, Any] = _read_json(self.dir / "camera.json")
        return cam

    @property
    def heightmap_camera(self) -> Dict[str, Any]:
        """The orthographic camera of the heightmap grid."""
        cam: Dict[str, Any] = _read_json(self.dir / "heightmap_camera.json")
        return cam

    def annotations(self, lighting: Optional[str] = None, frame: Optional[int] = None) -> List[Dict[str, Any]]:
        """The COCO annotations of this scene's image under ``lighting`` (default: the first),
        of the top view or of path frame ``frame``."""
        return self.dataset.annotations(int(self._image(lighting, frame)["id"]))

    def masks(self, lighting: Optional[str] = None, frame: Optional[int] = None) -> np.ndarray:
        """The annotation masks of one image, decoded: ``(N, H, W)`` uint8 of 0 / 1, in the
        order of :meth:`annotations`."""
        im = self._image(lighting, frame)
        anns = self.dataset.annotations(int(im["id"]))
        return decode_masks(anns, int(im["width"]), int(im["height"]))


def decode_masks(annotations: List[Dict[str, Any]], width: int, height: int) -> np.ndarray:
    """The masks of COCO annotations (RLE or polygons) as ``(N, height, width)`` uint8 0 / 1."""
    segs = json.dumps([a["segmentation"] for a in annotations])
    return _native.decode_masks(segs, width, height)


class Dataset:
    """A generated dataset folder: its manifest, COCO annotations and scenes.

    ``Dataset(root)[i]`` and ``dataset.scene("s00000-fi7")`` give :class:`Scene` objects whose
    properties read the files as numpy arrays; ``dataset.coco`` is the COCO file as a dict,
    with ``file_name``s relative to ``root``.
    """

    def __init__(self, root: Union[str, "os.PathLike[str]"]) -> None:
        #: The dataset folder (also the image root of its COCO file).
        self.root = Path(root)
        #: ``dataset.json``: scenes, the per-gradation table, totals, the resolved config.
        self.manifest: Dict[str, Any] = _read_json(self.root / "dataset.json")
        #: ``coco/annotations.json`` as a dict.
        self.coco: Dict[str, Any] = _read_json(self.root / "coco" / "annotations.json")
        try:
            #: Scene ids in plan order.
            self.scene_ids: List[str] = [str(s["id"]) for s in self.manifest["scenes"]]
        except (KeyError, TypeError) as e:
            raise BallastError(f"{self.root / 'dataset.json'}: not a dataset manifest (scenes: {e})") from None
        self._by_image = _annotations_by_image(self.coco, self.root / "coco" / "annotations.json")

    def __repr__(self) -> str:
        return f"Dataset({str(self.root)!r}, {len(self)} scenes)"

    def __len__(self) -> int:
        return len(self.scene_ids)

    def __getitem__(self, index: int) -> Scene:
        return Scene(self, self.scene_ids[index])

    def __iter__(self) -> Iterator[Scene]:
        return (Scene(self, s) for s in self.scene_ids)

    def scene(self, scene_id: str) -> Scene:
        """The scene with id ``scene_id``."""
        if scene_id not in self.scene_ids:
            raise BallastError(f"{self.root}: no scene '{scene_id}' in dataset.json")
        return Scene(self, scene_id)

    @property
    def images(self) -> List[Dict[str, Any]]:
        """The COCO image records (every scene under every lighting)."""
        images: List[Dict[str, Any]] = self.coco["images"]
        return images

    def annotations(self, image_id: int) -> List[Dict[str, Any]]:
        """The COCO annotations of image ``image_id``."""
        return list(self._by_image.get(int(image_id), []))
