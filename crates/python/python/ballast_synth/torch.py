"""PyTorch datasets of COCO instance segmentation (``pip install ballast-synth[torch]``).

Items are ``(image, target)`` as torchvision's detection models take them: ``image`` a float
tensor ``(3, H, W)`` in [0, 1], ``target`` a dict with ``boxes`` (``(N, 4)`` float, x0 y0 x1 y1),
``labels`` (``(N,)`` int64 category ids), ``masks`` (``(N, H, W)`` uint8), ``image_id`` (int),
``area`` (``(N,)`` float) and ``iscrowd`` (``(N,)`` int64). The image, boxes and masks are
torchvision's ``tv_tensors`` (``Image``, ``BoundingBoxes`` in XYXY, ``Mask``; plain tensors where
torchvision is not installed), so a torchvision v2 transform given as ``transform`` moves the
labels with the image, as it does for torchvision's own wrapped datasets (``area`` is then
recounted from the masks; follow a crop with ``v2.SanitizeBoundingBoxes()``, which drops the
boxes it emptied, as detection models refuse them). The datasets hold only
paths and the parsed COCO file and read every item from disk, so they pickle into ``DataLoader``
workers (``num_workers > 0``, fork or spawn) and share no state with them.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Tuple, Union

import numpy as np
import torch
from torch.utils.data import Dataset as _TorchDataset

from . import _native
from ._native import BallastError
from .dataset import _annotations_by_image, _read_json, _what, decode_masks, image_root

try:
    # Tensor subclasses: models take them as tensors, v2 transforms know what each one is.
    from torchvision import tv_tensors as _tv
except ImportError:  # torchvision < 0.16 or absent: plain tensors
    _tv = None

Target = Dict[str, Any]
Transform = Callable[[torch.Tensor, Target], Tuple[torch.Tensor, Target]]

__all__ = ["BallastDetection", "CocoDetection", "collate"]


class CocoDetection(_TorchDataset):  # type: ignore[type-arg]
    """Any COCO instance-segmentation file (generated, merged with ``coco merge``, or real
    images imported with ``coco from-via`` / ``from-masks``).

    ``image_dir`` defaults to the file's image root (:func:`ballast_synth.image_root`).
    Annotations without area (empty boxes) are left out, since detection models refuse them, and
    so are crowd regions (``iscrowd`` 1), which torchvision's detection references also leave out
    of training (a model would learn them as one object); ``crowd=True`` keeps them.
    Labels are the category ids, so a file whose annotations use category id 0 (the background
    label of torchvision's models) is refused; ``ballast-synth coco merge FILE --out NEW``
    renumbers its categories from 1. ``transform(image, target)`` returns the pair transformed.
    """

    def __init__(
        self,
        coco_file: Union[str, "os.PathLike[str]"],
        image_dir: Union[None, str, "os.PathLike[str]"] = None,
        transform: Optional[Transform] = None,
        crowd: bool = False,
    ) -> None:
        self.coco_file = Path(coco_file)
        self.crowd = crowd
        self.image_dir = Path(image_dir) if image_dir is not None else image_root(coco_file)
        self.transform = transform
        coco = _read_json(self.coco_file)
        self._anns = _annotations_by_image(coco, self.coco_file)
        try:
            self.images: List[Dict[str, Any]] = sorted(coco["images"], key=lambda im: int(im["id"]))
            self.categories: List[Dict[str, Any]] = coco.get("categories", [])
        except (KeyError, TypeError, ValueError) as e:
            raise BallastError(f"{self.coco_file}: not a COCO instance file ({_what(e)})") from None
        for anns in self._anns.values():
            for a in anns:
                if a.get("category_id") == 0:
                    # Labels are category ids, and torchvision's detection models take label 0
                    # for background: those objects would be trained as "no object".
                    raise BallastError(
                        f"{self.coco_file}: annotation {a.get('id')} has category_id 0, which "
                        "torchvision's detection models read as background; renumber the "
                        f"categories from 1 with `ballast-synth coco merge {self.coco_file} --out NEW.json`"
                    )

    def __len__(self) -> int:
        return len(self.images)

    def image_path(self, im: Dict[str, Any]) -> Path:
        """The file of COCO image record ``im``."""
        return self.image_dir / str(im["file_name"])

    def annotations(self, index: int) -> List[Dict[str, Any]]:
        """The annotations of item ``index`` that become its target (positive-size boxes; crowd
        regions only with ``crowd``)."""
        im = self.images[index]
        return [
            a
            for a in self._anns.get(int(im["id"]), [])
            if a["bbox"][2] > 0 and a["bbox"][3] > 0 and (self.crowd or not a.get("iscrowd", 0))
        ]

    def __getitem__(self, index: int) -> Tuple[torch.Tensor, Target]:
        im = self.images[index]
        try:
            image, target = self._item(im, index)
        except (KeyError, TypeError, ValueError, IndexError) as e:
            raise BallastError(f"{self.coco_file}: image {im.get('id')}: {_what(e)}") from None
        if self.transform is not None:
            image, target = self.transform(image, target)
            self._follow(target, im)
        return image, target

    def _follow(self, target: Target, im: Dict[str, Any]) -> None:
        """Brings ``area`` and ``iscrowd`` in step with what a transform did to the masks and
        boxes: v2 transforms resize and crop only tv_tensors, and SanitizeBoundingBoxes drops
        only what its labels_getter names. ``area`` is the masks' pixel count, as a mask's
        COCO area is; ``iscrowd`` is all zeros unless ``crowd`` kept some, which then only a
        transform that kept it aligned can keep."""
        masks, boxes = target.get("masks"), target.get("boxes")
        if isinstance(masks, torch.Tensor) and masks.dim() == 3:
            target["area"] = masks.flatten(1).sum(1).to(torch.float32)
        n = len(boxes) if isinstance(boxes, torch.Tensor) else None
        crowd = target.get("iscrowd")
        if n is None or not isinstance(crowd, torch.Tensor) or len(crowd) == n:
            return
        if crowd.any():
            raise BallastError(
                f"{self.coco_file}: image {im.get('id')}: the transform left {n} boxes but {len(crowd)} iscrowd "
                "flags; with crowd=True, have it keep them aligned (v2.SanitizeBoundingBoxes("
                "labels_getter=lambda s: (s[1]['labels'], s[1]['iscrowd'])))"
            )
        target["iscrowd"] = torch.zeros(n, dtype=torch.int64)

    def _item(self, im: Dict[str, Any], index: int) -> Tuple[torch.Tensor, Target]:
        w, h = int(im["width"]), int(im["height"])
        rgb = _native.read_rgb(str(self.image_path(im)))
        if rgb.shape[:2] != (h, w):
            raise ValueError(f"{im['file_name']} is {rgb.shape[1]}x{rgb.shape[0]}, the COCO file says {w}x{h}")
        image = torch.from_numpy(np.ascontiguousarray(rgb)).permute(2, 0, 1).float().div_(255.0)
        anns = self.annotations(index)
        masks = decode_masks(anns, w, h) if anns else np.zeros((0, h, w), dtype=np.uint8)
        boxes = [[a["bbox"][0], a["bbox"][1], a["bbox"][0] + a["bbox"][2], a["bbox"][1] + a["bbox"][3]] for a in anns]
        box_tensor = torch.tensor(boxes, dtype=torch.float32).reshape(-1, 4)
        mask_tensor = torch.from_numpy(masks)
        if _tv is not None:
            image = _tv.Image(image)
            box_tensor = _tv.BoundingBoxes(box_tensor, format="XYXY", canvas_size=(h, w))
            mask_tensor = _tv.Mask(mask_tensor)
        target: Target = {
            "boxes": box_tensor,
            "labels": torch.tensor([int(a["category_id"]) for a in anns], dtype=torch.int64),
            "masks": mask_tensor,
            "image_id": int(im["id"]),
            "area": torch.tensor([float(a.get("area", 0.0)) for a in anns], dtype=torch.float32),
            "iscrowd": torch.tensor([int(a.get("iscrowd", 0)) for a in anns], dtype=torch.int64),
        }
        return image, target


class BallastDetection(CocoDetection):
    """A generated dataset folder's ``coco/annotations.json`` (images under ``root``).

    With ``denoised`` it reads ``coco/annotations_denoised.json`` instead: the same labels, each
    image the denoised copy of its raw one (``rgb_<lighting>_denoised.png``). Finalize writes that
    file when every image has its copy (``outputs.denoised``); a dataset without it raises
    :class:`BallastError` here, not in a worker.
    """

    def __init__(
        self,
        root: Union[str, "os.PathLike[str]"],
        transform: Optional[Transform] = None,
        denoised: bool = False,
    ) -> None:
        self.denoised = denoised
        coco_file = Path(root) / "coco" / ("annotations_denoised.json" if denoised else "annotations.json")
        if denoised and not coco_file.is_file():
            raise BallastError(
                f"{root}: no denoised copy of every image ({coco_file} is missing; finalize writes it "
                "when every image has one): generate with outputs.denoised = true (--denoised, denoised=True)"
            )
        super().__init__(coco_file, Path(root), transform)


def collate(batch: List[Tuple[torch.Tensor, Target]]) -> Tuple[List[torch.Tensor], List[Target]]:
    """``DataLoader`` ``collate_fn`` for detection: images and targets as lists (sizes differ)."""
    return [b[0] for b in batch], [b[1] for b in batch]
