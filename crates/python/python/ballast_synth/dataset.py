"""Reading a generated dataset folder as numpy arrays (``Dataset(root)``)."""

from __future__ import annotations

import json
import operator
import os
from pathlib import Path
from typing import Any, Dict, Iterator, List, Optional, Tuple, Union, overload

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


def _index(value: Any) -> Optional[int]:
    """``value`` as a Python int when it is a whole number (an int or a numpy integer, as the
    masks, the instance map and the point cloud give), else ``None``; bools are not."""
    if isinstance(value, bool):
        return None
    try:
        return operator.index(value)
    except TypeError:
        return None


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
    no ``..``), and so does a scene's own ``scenes/<id>/coco.json``; any other COCO file from
    its own folder. Give this folder to Detectron2,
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
        self._pose_cache: Optional[Dict[int, Dict[str, Any]]] = None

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
        return [self._lighting(im) for im in self.images]

    def _lighting(self, im: Dict[str, Any]) -> str:
        try:
            return str(im["lighting"])
        except (KeyError, TypeError) as e:
            raise BallastError(
                f"{self.dataset.coco_path}: image {im.get('id') if isinstance(im, dict) else im!r} "
                f"of scene {self.id}: not an image record of this tool ({_what(e)})"
            ) from None

    def _records(self, frame: Optional[int]) -> List[Dict[str, Any]]:
        """The COCO image records of the top view (``frame`` None) or of path frame ``frame``."""
        if frame is not None:
            index = _index(frame)
            if index is None:
                raise BallastError(f"scene {self.id}: frame={frame!r} must be a frame index (an int)")
            frame = index
        return [
            im
            for im in self.dataset.coco["images"]
            if im.get("scene") == self.id and (None if "frame" not in im else int(im["frame"])) == frame
        ]

    def _image(self, lighting: Optional[str], frame: Optional[int]) -> Dict[str, Any]:
        records = self._records(frame)
        if not records and frame is None:
            raise BallastError(
                f"scene {self.id}: no images in {self.dataset.coco_path}"
                + ("" if self.id in self.dataset.scene_ids else " (and no such scene in dataset.json)")
            )
        if not records:
            raise BallastError(f"scene {self.id}: no path frame {frame} (has frames {self.frames})")
        name = lighting if lighting is not None else self._lighting(records[0])
        for im in records:
            if self._lighting(im) == name:
                return im
        raise BallastError(
            f"scene {self.id}: no image under lighting '{name}' (has {[self._lighting(im) for im in records]})"
        )

    def rgb(self, lighting: Optional[str] = None, denoised: bool = False, frame: Optional[int] = None) -> np.ndarray:
        """The 8-bit sRGB image under ``lighting`` (default: the first), ``(H, W, 3)`` uint8, of
        the top view or of path frame ``frame``; with ``denoised`` its denoised copy
        (``rgb_<lighting>_denoised.png``, ``_frame<kkk>`` last for a frame, written when the
        dataset was generated with ``outputs.denoised``)."""
        im = self._image(lighting, frame)
        name, suffix = self._lighting(im), "" if frame is None else f"_frame{_index(frame):03}"
        if not denoised:
            return _native.read_rgb(str(self.dataset.root / self._field(im, "file_name")))
        path = self.dir / f"rgb_{name}_denoised{suffix}.png"
        if not path.is_file():
            raise BallastError(
                f"scene {self.id}: no denoised copy of the '{name}' image ({path.name}); "
                "generate with outputs.denoised = true (--denoised, denoised=True)"
            )
        return _native.read_rgb(str(path))

    def radiance(self, lighting: Optional[str] = None, denoised: bool = False, frame: Optional[int] = None) -> np.ndarray:
        """The linear render behind :meth:`rgb` (same ``lighting``, ``denoised`` and ``frame``),
        ``(H, W, 3)`` float32 radiance as traced, before exposure and tone mapping:
        ``rgb_<lighting>[_denoised][_frame<kkk>].exr``, written when the dataset was generated
        with ``outputs.rgb_exr = true``."""
        im = self._image(lighting, frame)
        name, suffix = self._lighting(im), "" if frame is None else f"_frame{_index(frame):03}"
        path = self.dir / f"rgb_{name}{'_denoised' if denoised else ''}{suffix}.exr"
        if not path.is_file():
            what = "denoised copy" if denoised else "image"
            raise BallastError(
                f"scene {self.id}: no linear EXR of the '{name}' {what} ({path.name}); generate with "
                "outputs.rgb_exr = true" + (" and outputs.denoised = true" if denoised else "")
            )
        return _native.read_rgb_exr(str(path))

    def _field(self, im: Dict[str, Any], key: str) -> Any:
        try:
            return im[key]
        except KeyError:
            raise BallastError(
                f"{self.dataset.coco_path}: image {im.get('id')} of scene {self.id} has no '{key}'"
            ) from None

    @property
    def instance(self) -> np.ndarray:
        """Particle id of every pixel (0: fines, floor), ``(H, W)`` uint16."""
        return self.instance_at(None)

    @property
    def depth(self) -> np.ndarray:
        """Camera-space depth in metres, ``(H, W)`` float32 (inf where nothing was hit)."""
        return self.depth_at(None)

    def _view_file(self, stem: str, ext: str, frame: Optional[int]) -> Path:
        """``<stem>.<ext>`` of the top view, ``<stem>_frame<kkk>.<ext>`` of path frame ``frame``
        (checked to be one of :attr:`frames`)."""
        if frame is None:
            return self.dir / f"{stem}.{ext}"
        k = _index(frame)
        if k is None:
            raise BallastError(f"scene {self.id}: frame={frame!r} must be a frame index (an int)")
        if k not in self.frames:
            raise BallastError(f"scene {self.id}: no path frame {k} (has frames {self.frames})")
        return self.dir / f"{stem}_frame{k:03}.{ext}"

    def instance_at(self, frame: Optional[int] = None) -> np.ndarray:
        """:attr:`instance` of the top view (``frame`` None) or of path frame ``frame``
        (``instance_frame<kkk>.png``): the pass :meth:`masks` with that ``frame`` decode to."""
        return _native.read_gray16(str(self._view_file("instance", "png", frame)))

    def depth_at(self, frame: Optional[int] = None) -> np.ndarray:
        """:attr:`depth` of the top view or of path frame ``frame`` (``depth_frame<kkk>.exr``),
        along that frame's camera (:meth:`camera_at`)."""
        return _native.read_exr(str(self._view_file("depth", "exr", frame)))

    def camera_at(self, frame: Optional[int] = None) -> Dict[str, Any]:
        """:attr:`camera` of the top view or of path frame ``frame`` (``camera_frame<kkk>.json``):
        the camera that projects the frame's masks, depth and point positions."""
        cam: Dict[str, Any] = _read_json(self._view_file("camera", "json", frame))
        return cam

    @property
    def heightmap(self) -> np.ndarray:
        """Height above the floor in metres on the heightmap camera's grid, float32."""
        return _native.read_exr(str(self.dir / "heightmap.exr"))

    @property
    def pointcloud(self) -> np.ndarray:
        """The fused point cloud as a structured array with the fields of :data:`POINT_DTYPE`."""
        path = self.dir / "pointcloud.ply"
        if not path.is_file() and (self.dir / "scene.json").is_file():
            raise BallastError(
                f"scene {self.id}: no {path.name}; the dataset was generated with "
                "outputs.pointcloud = false"
            )
        cols = _native.read_pointcloud(str(path))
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
        the particle's pose in ``scene.json`` is applied to it here, as the pile places it:
        ``rotation * (scale * v) + translation``, the rotation a unit quaternion ``[x, y, z, w]``."""
        index = _index(particle_id)
        if index is None or index < 1:
            raise BallastError(f"scene {self.id}: particle_id={particle_id!r} must be a particle id (an int from 1)")
        particle_id = index
        world = self.dir / "meshes" / f"particle_{particle_id:05d}.ply"
        if world.is_file():
            return _native.read_mesh(str(world))
        pose = self._poses().get(particle_id)
        if pose is None:
            raise BallastError(f"scene {self.id}: no particle {particle_id} in {self.dir / 'scene.json'}")
        try:
            shape_id = int(pose["shape"])
        except (KeyError, TypeError, ValueError) as e:
            raise BallastError(
                f"{self.dir / 'scene.json'}: particle {particle_id}: not a pose ({_what(e)})"
            ) from None
        shape = self.dir / "meshes" / f"shape_{shape_id:05d}.ply"
        if not shape.is_file():
            raise BallastError(
                f"scene {self.id}: particle {particle_id} has no mesh ({world.name} or {shape.name}): "
                "only labelled particles have one"
            )
        try:
            return _native.pose_mesh(str(shape), json.dumps(pose))
        except BallastError as e:
            raise BallastError(f"{self.dir / 'scene.json'}: particle {particle_id}: {e}") from None

    def _poses(self) -> Dict[int, Dict[str, Any]]:
        """``scene.json``'s particles by id, read once per Scene: meshing every particle of a
        compact dataset would otherwise parse the file once per particle. The coarse particles
        and the small ones on the fines (``pile.small_particles``), which the paper layout
        labels too."""
        if self._pose_cache is None:
            poses: Dict[int, Dict[str, Any]] = {}
            key = "particles"
            try:
                poses.update((int(p["id"]), p) for p in self.meta["particles"])
                key = "pile.small_particles"
                poses.update((int(p["id"]), p) for p in self.meta["pile"].get("small_particles", []))
            except (AttributeError, KeyError, TypeError, ValueError) as e:
                raise BallastError(f"{self.dir / 'scene.json'}: {key}: {_what(e)}") from None
            self._pose_cache = poses
        return self._pose_cache

    @property
    def camera(self) -> Dict[str, Any]:
        """The top-down camera of the images (``camera.json``: intrinsics, pose, projection)."""
        return self.camera_at(None)

    @property
    def heightmap_camera(self) -> Dict[str, Any]:
        """The orthographic camera of the heightmap grid."""
        cam: Dict[str, Any] = _read_json(self.dir / "heightmap_camera.json")
        return cam

    def annotations(self, lighting: Optional[str] = None, frame: Optional[int] = None) -> List[Dict[str, Any]]:
        """The COCO annotations of this scene's image under ``lighting`` (default: the first),
        of the top view or of path frame ``frame``."""
        return self.dataset.annotations(int(self._field(self._image(lighting, frame), "id")))

    def masks(self, lighting: Optional[str] = None, frame: Optional[int] = None) -> np.ndarray:
        """The annotation masks of one image, decoded: ``(N, H, W)`` uint8 of 0 / 1, in the
        order of :meth:`annotations`."""
        im = self._image(lighting, frame)
        anns = self.dataset.annotations(int(self._field(im, "id")))
        try:
            return decode_masks(anns, int(self._field(im, "width")), int(self._field(im, "height")))
        except BallastError as e:
            raise BallastError(f"{self.dataset.coco_path}: image {im['id']}: {e}") from None


def decode_masks(annotations: List[Dict[str, Any]], width: int, height: int) -> np.ndarray:
    """The masks of COCO annotations (RLE or polygons) as ``(N, height, width)`` uint8 0 / 1."""
    w, h = _index(width), _index(height)
    if w is None or h is None or not (1 <= w < 2**32 and 1 <= h < 2**32):
        raise BallastError(f"image size {width!r}x{height!r}: must be whole numbers from 1")
    try:
        segs = json.dumps([a["segmentation"] for a in annotations])
    except (KeyError, TypeError) as e:
        raise BallastError(f"annotations: not COCO instance records ({_what(e)})") from None
    return _native.decode_masks(segs, w, h)


class Dataset:
    """A generated dataset folder: its manifest, COCO annotations and scenes.

    ``Dataset(root)[i]`` and ``dataset.scene("s00000-fi7")`` give :class:`Scene` objects whose
    properties read the files as numpy arrays; ``dataset.coco`` is the COCO file as a dict,
    with ``file_name``s relative to ``root``.
    """

    def __init__(self, root: Union[str, "os.PathLike[str]"]) -> None:
        #: The dataset folder (also the image root of its COCO file).
        self.root = Path(root)
        manifest = self.root / "dataset.json"
        if not manifest.is_file() and (self.root / "scenes").is_dir() and (self.root / "config.toml").is_file():
            raise BallastError(
                f"{manifest}: not there yet: the dataset is not finalized (its scenes are being made, "
                "or shards are missing); `ballast-synth generate --finalize --out DIR` or "
                "generate(out=DIR, finalize=True) writes it once every scene is complete"
            )
        #: ``dataset.json``: scenes, the per-gradation table, totals, the resolved config.
        self.manifest: Dict[str, Any] = _read_json(manifest)
        #: The dataset's COCO file, ``coco/annotations.json``.
        self.coco_path = self.root / "coco" / "annotations.json"
        #: ``coco/annotations.json`` as a dict.
        self.coco: Dict[str, Any] = _read_json(self.coco_path)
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

    @overload
    def __getitem__(self, index: int) -> Scene: ...
    @overload
    def __getitem__(self, index: slice) -> List[Scene]: ...
    def __getitem__(self, index: Union[int, slice]) -> Union[Scene, List[Scene]]:
        if isinstance(index, slice):
            return [Scene(self, s) for s in self.scene_ids[index]]
        return Scene(self, self.scene_ids[index])

    def __iter__(self) -> Iterator[Scene]:
        return (Scene(self, s) for s in self.scene_ids)

    def scene(self, scene_id: str) -> Scene:
        """The scene with id ``scene_id``."""
        if not isinstance(scene_id, str):
            raise BallastError(f"{self.root}: scene id {scene_id!r} must be a str like {self.scene_ids[:1]}")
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
