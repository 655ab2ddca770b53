"""Interop check of a generated dataset with the field's own tools.

pycocotools loads coco/annotations.json; every annotation's annToMask must equal
instance.png == particle_id pixel for pixel, with bbox and area agreeing; plyfile reads every
pointcloud.ply with the ten documented properties. Prints one line per check and exits
non-zero on the first mismatch.
"""
import json
import os
import sys

import numpy as np
from PIL import Image
from plyfile import PlyData
from pycocotools import mask as mask_utils
from pycocotools.coco import COCO

root = sys.argv[1]
coco = COCO(os.path.join(root, "coco", "annotations.json"))
assert [c["id"] for c in coco.loadCats(coco.getCatIds())] == [1], "category ids"
assert coco.loadCats(1)[0]["name"] == "ballast"
n = 0
for img in coco.loadImgs(coco.getImgIds()):
    scene_dir = os.path.join(root, "scenes", img["scene"])
    inst = np.array(Image.open(os.path.join(scene_dir, "instance.png")))
    assert inst.dtype in (np.uint16, np.int32, np.uint32), inst.dtype
    assert inst.shape == (img["height"], img["width"])
    # file_name is relative to the dataset folder (the image root), with no "..".
    assert ".." not in img["file_name"].split("/"), img["file_name"]
    assert os.path.isfile(os.path.join(root, img["file_name"])), img["file_name"]
    for ann in coco.loadAnns(coco.getAnnIds(imgIds=[img["id"]])):
        want = (inst == ann["particle_id"]).astype(np.uint8)
        got = coco.annToMask(ann)
        if not np.array_equal(got, want):
            sys.exit(f"mask mismatch: annotation {ann['id']} (particle {ann['particle_id']}, {img['file_name']})")
        # The RLE string must be exactly what pycocotools itself encodes.
        ref = mask_utils.encode(np.asfortranarray(want))
        if ref["counts"].decode() != ann["segmentation"]["counts"]:
            sys.exit(f"RLE differs from pycocotools' encoding: annotation {ann['id']}")
        ys, xs = np.nonzero(want)
        bbox = [float(xs.min()), float(ys.min()), float(xs.max() - xs.min() + 1), float(ys.max() - ys.min() + 1)]
        if ann["bbox"] != bbox or list(mask_utils.toBbox(ref)) != bbox:
            sys.exit(f"bbox mismatch: annotation {ann['id']}: {ann['bbox']} vs {bbox}")
        if ann["area"] != float(want.sum()) or float(mask_utils.area(ref)) != ann["area"]:
            sys.exit(f"area mismatch: annotation {ann['id']}")
        assert ann["category_id"] == 1 and ann["iscrowd"] == 0
        n += 1
print(f"pycocotools: {n} annotations equal the instance pass")

expected = [("x", "f4"), ("y", "f4"), ("z", "f4"), ("red", "u1"), ("green", "u1"), ("blue", "u1"),
            ("nx", "f4"), ("ny", "f4"), ("nz", "f4"), ("particle_id", "i4")]
clouds = 0
for scene in sorted(os.listdir(os.path.join(root, "scenes"))):
    path = os.path.join(root, "scenes", scene, "pointcloud.ply")
    if scene.startswith(".") or not os.path.isfile(path):
        continue
    ply = PlyData.read(path)
    v = ply["vertex"].data
    got = [(name, v.dtype[name].str.lstrip("<>|=")) for name in v.dtype.names]
    if got != expected:
        sys.exit(f"{path}: properties {got}")
    assert len(v) > 0
    nrm = np.sqrt(v["nx"] ** 2 + v["ny"] ** 2 + v["nz"] ** 2)
    assert np.all(np.abs(nrm - 1) < 1e-3), "normals must be unit length"
    clouds += 1
print(f"plyfile: {clouds} point clouds with the ten properties")
