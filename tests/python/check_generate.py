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
    # A camera-path frame's image has its own instance pass (rgb_sun_frame001.png: instance_frame001.png).
    name = os.path.basename(img["file_name"])
    frame_of = name[name.rfind("_frame"):-len(".png")] if "_frame" in name else ""
    inst = np.array(Image.open(os.path.join(scene_dir, f"instance{frame_of}.png")))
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
    # The cloud is of the sample: the container's footprint, not the floor around it.
    box = json.load(open(os.path.join(root, "scenes", scene, "scene.json")))["pile"]["container"]
    half = np.array([box["width"], box["depth"]]) / 2 + 1e-6
    if np.any(np.abs(v["x"]) > half[0]) or np.any(np.abs(v["y"]) > half[1]):
        sys.exit(f"{path}: points outside the {box['width']} x {box['depth']} m container")
    clouds += 1
print(f"plyfile: {clouds} point clouds with the ten properties")

# 3D labels: every particle the 2D labels or the cloud name has a mesh (world or library shape
# + pose), a box that holds it tightly, and a morphology row whose a, b, c are the box's sides.
manifest = json.load(open(os.path.join(root, "dataset.json")))
boxes_checked = 0
for scene in sorted(os.listdir(os.path.join(root, "scenes"))):
    sdir = os.path.join(root, "scenes", scene)
    if scene.startswith(".") or not os.path.isfile(os.path.join(sdir, "scene.json")):
        continue
    doc = json.load(open(os.path.join(sdir, "scene.json")))
    poses = {p["id"]: p for p in doc["particles"] + doc["pile"].get("small_particles", [])}
    named = set(np.unique(np.array(Image.open(os.path.join(sdir, "instance.png")))).tolist())
    cloud = os.path.join(sdir, "pointcloud.ply")
    if os.path.isfile(cloud):
        named |= set(np.unique(PlyData.read(cloud)["vertex"].data["particle_id"]).tolist())
    named.discard(0)
    boxes = {b["particle_id"]: b for b in json.load(open(os.path.join(sdir, "boxes3d.json")))["boxes"]}
    morph = {}
    with open(os.path.join(sdir, "morphology.csv")) as f:
        head = f.readline().strip().split(",")
        for line in f:
            row = dict(zip(head, line.strip().split(",")))
            morph[int(row["particle_id"])] = row
    for pid in sorted(named):
        if pid not in boxes or pid not in morph:
            sys.exit(f"{scene}: particle {pid} is labelled in 2D or the cloud but has no box or morphology row")
        world = os.path.join(sdir, "meshes", f"particle_{pid:05d}.ply")
        if os.path.isfile(world):
            v = PlyData.read(world)["vertex"].data
            pts = np.stack([v["x"], v["y"], v["z"]], axis=1).astype(np.float64)
        else:
            p = poses[pid]
            v = PlyData.read(os.path.join(sdir, "meshes", f"shape_{p['shape']:05d}.ply"))["vertex"].data
            local = np.stack([v["x"], v["y"], v["z"]], axis=1).astype(np.float64) * p["scale"]
            x, y, z, w = p["rotation"]
            rot = np.array([
                [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
            ])
            pts = local @ rot.T + np.array(p["translation"])
        b = boxes[pid]
        if abs(np.linalg.det(np.array(b["axes"])) - 1) > 1e-9:
            sys.exit(f"{scene}: particle {pid}: box axes {b['axes']} are not a rotation (left-handed?)")
        local = (pts - np.array(b["center"])) @ np.array(b["axes"]).T
        half = np.array(b["size"]) / 2
        reach = np.abs(local).max(axis=0)
        if np.any(reach > half + 1e-6) or np.any(reach < half - 1e-6):
            sys.exit(f"{scene}: particle {pid}: box half sides {half} but the mesh reaches {reach}")
        abc = sorted(float(morph[pid][k]) for k in ("a_mm", "b_mm", "c_mm"))
        if np.max(np.abs(np.array(abc) - np.sort(np.array(b["size"]) * 1e3))) > 1e-3:
            sys.exit(f"{scene}: particle {pid}: box sides {sorted(np.array(b['size']) * 1e3)} mm, morphology a, b, c {abc}")
        boxes_checked += 1
print(f"plyfile: {boxes_checked} labelled particles have a mesh, a tight box and their morphology")

# overlay.png outlines exactly the particles the top view's first image annotates, and the
# dataset's drop count is, image by image, the visible particles it does not annotate.
dropped = 0
overlaid = set()
for img in coco.loadImgs(coco.getImgIds()):
    sdir = os.path.join(root, "scenes", img["scene"])
    stem = os.path.basename(img["file_name"])[len("rgb_"):-len(".png")]
    frame = stem[stem.rfind("_frame"):] if "_frame" in stem else ""
    inst = np.array(Image.open(os.path.join(sdir, f"instance{frame}.png"))).astype(np.int64)
    kept = {a["particle_id"] for a in coco.loadAnns(coco.getAnnIds(imgIds=[img["id"]]))}
    visible = set(np.unique(inst).tolist()) - {0}
    dropped += len(visible - kept)
    # The overlay is drawn on the plain render of the top view's first lighting, the first
    # image of its scene; [photo] options change the image file, not the overlay's base.
    if frame or img["scene"] in overlaid:
        continue
    overlaid.add(img["scene"])
    photo = json.load(open(os.path.join(sdir, "scene.json")))["recipe"].get("photo", [])
    if any(k != "seed" and v not in (None, 0, 0.0) for p in photo for k, v in p.items()):
        continue
    over = np.array(Image.open(os.path.join(sdir, "overlay.png")).convert("RGB")).astype(np.int64)
    rgb = np.array(Image.open(os.path.join(root, img["file_name"])).convert("RGB")).astype(np.int64)
    if img["width"] >= 1000:
        continue  # outlines are thickened there; the exact rule below is the 1-pixel one
    ann = np.where(np.isin(inst, list(kept)), inst, 0)
    pad = np.pad(ann, 1, constant_values=-1)
    edge = (ann != 0) & ((pad[1:-1, 2:] != ann) | (pad[1:-1, :-2] != ann) | (pad[2:, 1:-1] != ann) | (pad[:-2, 1:-1] != ann))
    changed = np.any(over != rgb, axis=2)
    if np.any(changed & ~edge):
        sys.exit(f"{img['scene']}: overlay.png marks {int((changed & ~edge).sum())} pixels off the annotated particles' outlines")
    if changed.sum() < 0.99 * edge.sum():
        sys.exit(f"{img['scene']}: overlay.png outlines {int(changed.sum())} of {int(edge.sum())} outline pixels")
total = sum(manifest["totals"]["masks_dropped"].values())
if total != dropped:
    sys.exit(f"dataset.json masks_dropped {total}, but the images leave {dropped} visible particles unannotated")
print(f"overlay.png outlines the annotated particles; {dropped} masks dropped over all images, as dataset.json says")
