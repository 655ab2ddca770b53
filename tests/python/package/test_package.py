"""The Python package against the CLI and against the field's own readers (issue 15)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any, Dict

import numpy as np
import OpenEXR
import plyfile
import pytest
from PIL import Image
from pycocotools import mask as mask_utils

import ballast_synth
from ballast_synth import BallastError, Dataset

REPO = Path(__file__).resolve().parents[3]


def _strip_timings(v: Any) -> Any:
    if isinstance(v, dict):
        return {k: _strip_timings(x) for k, x in v.items() if k != "timings"}
    if isinstance(v, list):
        return [_strip_timings(x) for x in v]
    return v


def snapshot(root: Path) -> Dict[str, bytes]:
    """Every file's bytes, JSON files with their wall-clock `timings` removed (as the Rust
    tests compare datasets)."""
    out = {}
    for p in sorted(root.rglob("*")):
        if p.is_file():
            b = p.read_bytes()
            if p.suffix == ".json":
                b = json.dumps(_strip_timings(json.loads(b)), sort_keys=True).encode()
            out[str(p.relative_to(root))] = b
    return out


def test_generate_writes_the_same_bytes_as_the_cli(datasets: Dict[str, Path]) -> None:
    a, b = snapshot(datasets["py"]), snapshot(datasets["cli"])
    assert sorted(a) == sorted(b)
    assert "coco/annotations.json" in a and any(k.endswith("rgb_sun.png") for k in a)
    differ = [k for k in a if a[k] != b[k]]
    assert not differ, differ
    # Another seed gives another dataset (the dict config was read, the override applied).
    assert snapshot(datasets["held_out"])["coco/annotations.json"] != a["coco/annotations.json"]


def test_the_scheduler_shard_noise_threshold_and_denoised_work_as_the_cli_flags(
    work: Path, cli: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A Slurm array task (task 1 of 2) with adaptive sampling, denoised copies and compact
    meshes from Python writes what the CLI writes with ``--shard 1/2 --noise-threshold 0.05
    --denoised --compact-meshes``: the second scene only, same bytes."""
    # 8 spp with a test every 4 samples, so pixels can stop early (the tiny config's 2 spp is
    # below the default min_spp, which is refused with a noise threshold).
    cfg = work / "adaptive.toml"
    tiny = (work / "tiny.toml").read_text()
    cfg.write_text(tiny.replace("spp = 2\n", "spp = 8\nmin_spp = 4\n"))
    assert cfg.read_text() != tiny
    monkeypatch.setenv("SLURM_ARRAY_TASK_ID", "1")
    monkeypatch.setenv("SLURM_ARRAY_TASK_COUNT", "2")
    py = work / "py_shard"
    report = ballast_synth.generate(
        cfg,
        out=py,
        noise_threshold=0.05,
        denoised=True,
        compact_meshes=True,
        threads=2,
        progress=False,
    )
    assert report["generated"] == ["s00001-fi39"], report
    monkeypatch.delenv("SLURM_ARRAY_TASK_ID")
    monkeypatch.delenv("SLURM_ARRAY_TASK_COUNT")
    c = work / "cli_shard"
    subprocess.run(
        [str(cli), "generate", "--config", str(cfg), "--out", str(c),
         "--shard", "1/2", "--noise-threshold", "0.05", "--denoised", "--compact-meshes", "--threads", "2"],
        check=True,
        capture_output=True,
    )
    a, b = snapshot(py), snapshot(c)
    assert sorted(a) == sorted(b)
    assert [k for k in a if a[k] != b[k]] == []
    assert "noise_threshold = 0.05" in (py / "config.toml").read_text()
    assert "denoised = true" in (py / "config.toml").read_text()
    assert 'meshes = "compact"' in (py / "config.toml").read_text()
    meshes = [k for k in a if "/meshes/" in k]
    assert meshes and all("/meshes/shape_" in k for k in meshes), meshes
    raw = sorted(k for k in a if k.endswith(".png") and "/rgb_" in k and "_denoised" not in k)
    assert raw and all(k.replace(".png", "_denoised.png") in a for k in raw), sorted(a)


def test_scene_mesh_is_the_world_mesh_with_world_or_compact_meshes(datasets: Dict[str, Path], work: Path) -> None:
    """Scene.mesh of a compact dataset assembles each particle from its shape and pose: the
    world mesh of the same scene generated with world meshes, which is plyfile's reading."""
    out = work / "compact"
    ballast_synth.generate(work / "tiny.toml", out=out, compact_meshes=True, threads=2, progress=False)
    for compact in Dataset(out):
        world = Dataset(datasets["py"]).scene(compact.id)
        ids = [int(p["id"]) for p in world.meta["particles"]]
        assert len(ids) > 10
        for pid in ids:
            v, f = world.mesh(pid)
            ply = plyfile.PlyData.read(str(world.dir / "meshes" / f"particle_{pid:05d}.ply"))
            want = np.stack([ply["vertex"][k] for k in ("x", "y", "z")], axis=1)
            assert v.dtype == np.float64 and f.dtype == np.uint32
            assert np.array_equal(v, want.astype(np.float64))
            assert np.array_equal(f, np.stack(ply["face"]["vertex_indices"]))
            cv, cf = compact.mesh(pid)
            assert not (compact.dir / "meshes" / f"particle_{pid:05d}.ply").exists()
            assert np.array_equal(cf, f)
            assert np.abs(cv - v).max() < 1e-9, pid
    with pytest.raises(BallastError, match="no particle 99999"):
        compact.mesh(99999)
    with pytest.raises(BallastError, match="particle_id"):
        compact.mesh("3")  # type: ignore[arg-type]


def test_scene_mesh_of_the_paper_layouts_small_particles_with_compact_meshes(work: Path) -> None:
    """The paper layout labels its small particles too, whose poses are under
    ``pile.small_particles``: Scene.mesh gives each the world mesh, with compact meshes too."""
    import tomllib

    cfg = tomllib.loads((work / "tiny.toml").read_text())
    cfg["gradations"] = ["fi39"]
    cfg["pile"]["layout"] = "paper"
    meshes = {}
    for mode in ("world", "compact"):
        out = work / f"paper-{mode}"
        cfg.setdefault("outputs", {})["meshes"] = mode
        ballast_synth.generate(cfg, out=out, threads=2, progress=False)
        meshes[mode] = Dataset(out)[0]
    world, compact = meshes["world"], meshes["compact"]
    small = [int(p["id"]) for p in world.meta["pile"]["small_particles"]]
    boxes = json.loads((world.dir / "boxes3d.json").read_text())["boxes"]
    labelled = {int(b["particle_id"]) for b in boxes}
    assert len(small) > 20 and set(small) <= labelled
    for pid in small:
        v, f = world.mesh(pid)
        cv, cf = compact.mesh(pid)
        assert np.array_equal(cf, f) and np.abs(cv - v).max() < 1e-9, pid


def test_a_bad_config_raises_naming_key_and_line_and_completed_scenes_stay(
    datasets: Dict[str, Path], work: Path, cli: Path
) -> None:
    out = work / "resume"
    shutil.copytree(datasets["py"], out)
    before = snapshot(out / "scenes")
    bad = work / "bad.toml"
    text = (work / "tiny.toml").read_text().replace("spp = 2", "spp = 2\nsppp = 4")
    bad.write_text(text)
    line = text.splitlines().index("sppp = 4") + 1
    with pytest.raises(BallastError) as e:
        ballast_synth.generate(bad, out=out, progress=False)
    msg = str(e.value)
    assert "bad.toml" in msg and "sppp" in msg and f"line {line}" in msg, msg
    # The CLI says the same.
    r = subprocess.run([str(cli), "generate", "--config", str(bad), "--out", str(out)], capture_output=True, text=True)
    assert r.returncode == 1 and r.stderr.strip() == f"error: {msg}", r.stderr
    with pytest.raises(BallastError, match=r"render\.spp.*0"):
        ballast_synth.generate({"render": {"spp": 0}}, out=out, progress=False)
    with pytest.raises(BallastError, match="config dict.*colour"):
        ballast_synth.generate({"render": {"colour": 1}}, out=out, progress=False)
    assert snapshot(out / "scenes") == before
    # And the dataset still resumes: nothing to redo.
    report = ballast_synth.generate(work / "tiny.toml", out=out, progress=False)
    assert report["generated"] == [] and len(report["skipped"]) == 2 and report["table"]


def test_dataset_arrays_equal_what_pillow_plyfile_and_openexr_read(datasets: Dict[str, Path]) -> None:
    d = Dataset(datasets["py"])
    assert len(d) == 2 and d.scene_ids == ["s00000-fi7", "s00001-fi39"]
    with open(d.root / "coco" / "annotations.json") as f:
        assert d.coco == json.load(f)
    for s in d:
        assert s.lightings == ["sun", "overcast", "sun_2"]
        for light in s.lightings:
            want = np.asarray(Image.open(s.dir / f"rgb_{light}.png").convert("RGB"))
            got = s.rgb(light)
            assert got.dtype == np.uint8 and got.shape == (96, 96, 3)
            assert np.array_equal(got, want)
        inst = s.instance
        assert inst.dtype == np.uint16 and np.array_equal(inst, np.asarray(Image.open(s.dir / "instance.png")))
        for name, arr in (("depth.exr", s.depth), ("heightmap.exr", s.heightmap)):
            with OpenEXR.File(str(s.dir / name)) as f:
                (ch,) = f.channels().values()
                want = np.asarray(ch.pixels)
            assert arr.dtype == np.float32 and arr.shape == want.shape
            assert np.array_equal(arr, want, equal_nan=True), name
        pc = s.pointcloud
        v = plyfile.PlyData.read(str(s.dir / "pointcloud.ply"))["vertex"].data
        assert len(pc) == len(v) > 0
        for field in pc.dtype.names or ():
            assert np.array_equal(pc[field], v[field]), field
        with open(s.dir / "camera.json") as f:
            assert s.camera == json.load(f)
        assert s.meta["summary"]["id"] == s.id
        # Masks decoded from the COCO file equal pycocotools' decoding and the id pass.
        anns = s.annotations("sun")
        masks = s.masks("sun")
        assert len(anns) == masks.shape[0] > 0
        for a, m in zip(anns, masks):
            assert np.array_equal(m, mask_utils.decode(a["segmentation"]))
            assert np.array_equal(m, (inst == a["particle_id"]).astype(np.uint8))
    # file_name is relative to the dataset folder, its image root, with no "..".
    assert ballast_synth.image_root(d.root / "coco" / "annotations.json") == d.root
    for im in d.images:
        assert ".." not in im["file_name"].split("/") and (d.root / im["file_name"]).is_file()


def test_torch_targets_are_the_id_pass_through_a_dataloader_with_two_workers(datasets: Dict[str, Path]) -> None:
    torch = pytest.importorskip("torch")
    from ballast_synth.torch import BallastDetection, collate

    root = datasets["py"]
    ds = BallastDetection(root)
    coco = Dataset(root)
    loader = torch.utils.data.DataLoader(ds, batch_size=2, num_workers=2, collate_fn=collate)
    seen = 0
    for images, targets in loader:
        for image, t in zip(images, targets):
            im = next(i for i in coco.images if i["id"] == t["image_id"])
            inst = np.asarray(Image.open(root / "scenes" / im["scene"] / "instance.png"))
            rgb = np.asarray(Image.open(root / im["file_name"]).convert("RGB"))
            assert image.dtype == torch.float32 and tuple(image.shape) == (3, 96, 96)
            assert torch.equal(image, torch.from_numpy(rgb).permute(2, 0, 1).float() / 255)
            anns = [a for a in coco.annotations(im["id"]) if a["bbox"][2] > 0]
            n = len(anns)
            assert n > 0 and t["masks"].shape == (n, 96, 96) and t["masks"].dtype == torch.uint8
            assert t["boxes"].shape == (n, 4) and t["labels"].tolist() == [1] * n
            assert t["iscrowd"].tolist() == [0] * n
            for a, m, box, area in zip(anns, t["masks"], t["boxes"], t["area"]):
                want = inst == a["particle_id"]
                assert np.array_equal(m.numpy(), want.astype(np.uint8)), a["particle_id"]
                ys, xs = np.nonzero(want)
                assert box.tolist() == [xs.min(), ys.min(), xs.max() + 1, ys.max() + 1]
                assert float(area) == want.sum()
            seen += 1
    assert seen == len(coco.images) == 6


def test_torchvision_v2_transforms_move_the_labels_with_the_image_and_crowds_stay_out(
    datasets: Dict[str, Path], tmp_path: Path
) -> None:
    """A v2 flip mirrors boxes and masks as it mirrors the image, and a crop keeps boxes and
    masks of the kept region (SanitizeBoundingBoxes finds the boxes); a crowd region of a
    foreign COCO file is no training target unless asked for."""
    torch = pytest.importorskip("torch")
    v2 = pytest.importorskip("torchvision.transforms.v2")
    from ballast_synth.torch import BallastDetection, CocoDetection

    root = datasets["py"]
    (image, t) = BallastDetection(root)[0]
    (fimage, ft) = BallastDetection(root, transform=v2.RandomHorizontalFlip(p=1.0))[0]
    w = image.shape[-1]
    assert torch.equal(fimage, image.flip(-1))
    assert torch.equal(ft["masks"], t["masks"].flip(-1))
    want = torch.stack([w - t["boxes"][:, 2], t["boxes"][:, 1], w - t["boxes"][:, 0], t["boxes"][:, 3]], dim=1)
    assert torch.equal(ft["boxes"], want)
    crop = v2.Compose([v2.RandomCrop(48), v2.SanitizeBoundingBoxes()])
    torch.manual_seed(0)
    cimage, ct = BallastDetection(root, transform=crop)[0]
    assert cimage.shape[-2:] == (48, 48) and ct["masks"].shape[-2:] == (48, 48)
    assert len(ct["boxes"]) == len(ct["labels"]) == len(ct["masks"]) == len(ct["area"]) == len(ct["iscrowd"]) > 0
    assert len(ct["boxes"]) < len(t["boxes"]), "the crop dropped some stones"
    # area follows the masks (a resize halves both sides), iscrowd the boxes.
    assert torch.equal(ct["area"], ct["masks"].flatten(1).sum(1).float())
    _, rt = BallastDetection(root, transform=v2.Resize(48))[0]
    assert torch.equal(rt["area"], rt["masks"].flatten(1).sum(1).float())
    assert rt["area"].sum() < 0.3 * t["area"].sum()
    for m, box in zip(ct["masks"], ct["boxes"]):
        # The crop clamps a box to its window: it still holds all of its mask there.
        ys, xs = np.nonzero(m.numpy())
        x0, y0, x1, y1 = box.tolist()
        assert x0 <= xs.min() and y0 <= ys.min() and xs.max() + 1 <= x1 and ys.max() + 1 <= y1

    coco = json.loads((root / "coco" / "annotations.json").read_text())
    crowd = dict(coco["annotations"][0], id=10**6, iscrowd=1)
    coco["annotations"].append(crowd)
    f = root / "coco" / "with_crowd.json"
    f.write_text(json.dumps(coco))
    try:
        index = [im["id"] for im in sorted(coco["images"], key=lambda im: im["id"])].index(crowd["image_id"])
        plain, kept = CocoDetection(f), CocoDetection(f, crowd=True)
        assert len(kept[index][1]["boxes"]) == len(plain[index][1]["boxes"]) + 1
        assert plain[index][1]["iscrowd"].sum() == 0 and kept[index][1]["iscrowd"].sum() == 1
    finally:
        f.unlink()


def test_a_category_id_of_zero_is_refused_and_coco_merge_renumbers_it(datasets: Dict[str, Path], cli: Path) -> None:
    """Labels are category ids, and torchvision's detection models read label 0 as
    background: a foreign file numbering its categories from 0 would train its first class as
    no object. It is refused, naming the remedy, which then loads with labels from 1."""
    pytest.importorskip("torch")
    from ballast_synth.torch import CocoDetection

    root = datasets["py"]
    coco = json.loads((root / "coco" / "annotations.json").read_text())
    for c in coco["categories"]:
        c["id"] -= 1
    for a in coco["annotations"]:
        a["category_id"] -= 1
    assert {a["category_id"] for a in coco["annotations"]} == {0}
    f = root / "coco" / "from_zero.json"
    f.write_text(json.dumps(coco))
    fixed = root / "coco" / "from_one.json"
    try:
        with pytest.raises(BallastError, match=r"category_id 0, .*background.*coco merge"):
            CocoDetection(f)
        subprocess.run([str(cli), "coco", "merge", str(f), "--out", str(fixed)], check=True, capture_output=True)
        ds, plain = CocoDetection(fixed), CocoDetection(root / "coco" / "annotations.json")
        assert len(ds) == len(plain)
        _, t = ds[0]
        _, p = plain[0]
        assert t["labels"].tolist() == p["labels"].tolist() and set(t["labels"].tolist()) == {1}
        assert (t["masks"] == p["masks"]).all()
    finally:
        f.unlink()
        fixed.unlink(missing_ok=True)


def test_denoised_copies_load_from_scene_and_torch_with_the_raw_labels(
    datasets: Dict[str, Path], work: Path
) -> None:
    """A dataset generated with ``denoised=True`` gives its denoised images through
    ``Scene.rgb(denoised=True)`` and ``BallastDetection(denoised=True)``, with the raw images'
    labels; a dataset without them says so by name."""
    from ballast_synth.torch import BallastDetection

    dn = work / "denoised"
    ballast_synth.generate(work / "tiny.toml", out=dn, fi=[7], denoised=True, threads=2, progress=False)
    scene = Dataset(dn)[0]
    for lighting in scene.lightings:
        clean = scene.rgb(lighting, denoised=True)
        pil = np.asarray(Image.open(scene.dir / f"rgb_{lighting}_denoised.png").convert("RGB"))
        assert np.array_equal(clean, pil), lighting
        assert not np.array_equal(clean, scene.rgb(lighting)), lighting
    raw, den = BallastDetection(dn), BallastDetection(dn, denoised=True)
    assert len(raw) == len(den) == len(scene.lightings)
    for i in range(len(den)):
        (img_r, t_r), (img_d, t_d) = raw[i], den[i]
        name = den.images[i]["file_name"]
        assert name == raw.images[i]["file_name"].replace(".png", "_denoised.png"), name
        pil = np.asarray(Image.open(dn / name).convert("RGB"))
        assert np.array_equal((img_d.permute(1, 2, 0) * 255).round().byte().numpy(), pil), name
        assert not np.array_equal(img_r.numpy(), img_d.numpy()), name
        assert all(np.array_equal(t_r[k], t_d[k]) for k in ("boxes", "labels", "masks")), name
    # The dataset made without the option has no copies, and both readers say which is missing.
    with pytest.raises(BallastError, match="denoised"):
        Dataset(datasets["py"])[0].rgb(denoised=True)
    with pytest.raises(BallastError, match="no denoised copy"):
        BallastDetection(datasets["py"], denoised=True)


def test_path_frames_are_images_of_their_own_with_their_masks_and_copies(datasets: Dict[str, Path], work: Path) -> None:
    """With ``[render.trajectory]`` the top view stays one image per lighting (``lightings``),
    and each frame's images, denoised copies and masks come by ``frame=``, matching the frame's
    own files and id pass; ``BallastDetection(denoised=True)`` finds the frames' copies too."""
    from ballast_synth.torch import BallastDetection

    cfg = work / "frames.toml"
    cfg.write_text((work / "tiny.toml").read_text() + "\n[render.trajectory]\nframes = 2\n[outputs]\nrgb_exr = true\n")
    out = work / "frames"
    ballast_synth.generate(cfg, out=out, fi=[7], denoised=True, threads=2, progress=False)
    scene = Dataset(out)[0]
    assert scene.frames == [0, 1]
    assert scene.lightings == ["sun", "overcast", "sun_2"]
    assert np.array_equal(scene.rgb("sun"), np.asarray(Image.open(scene.dir / "rgb_sun.png").convert("RGB")))
    for k in scene.frames:
        inst = np.asarray(Image.open(scene.dir / f"instance_frame{k:03}.png"))
        for lighting in scene.lightings:
            for denoised, name in ((False, f"rgb_{lighting}_frame{k:03}.png"), (True, f"rgb_{lighting}_denoised_frame{k:03}.png")):
                pil = np.asarray(Image.open(scene.dir / name).convert("RGB"))
                assert np.array_equal(scene.rgb(lighting, denoised=denoised, frame=k), pil), name
            anns, masks = scene.annotations(lighting, frame=k), scene.masks(lighting, frame=k)
            assert len(anns) == masks.shape[0] > 0
            for a, m in zip(anns, masks):
                assert np.array_equal(m, (inst == a["particle_id"]).astype(np.uint8)), (k, lighting)
            # The linear renders behind the PNGs, as OpenEXR reads them.
            for denoised, name in ((False, f"rgb_{lighting}_frame{k:03}.exr"), (True, f"rgb_{lighting}_denoised_frame{k:03}.exr")):
                with OpenEXR.File(str(scene.dir / name)) as f:
                    ch = f.channels()
                    want = np.asarray(ch["RGB"].pixels) if "RGB" in ch else np.stack([np.asarray(ch[c].pixels) for c in "RGB"], axis=-1)
                got = scene.radiance(lighting, denoised=denoised, frame=k)
                assert got.dtype == np.float32 and got.shape == inst.shape + (3,), name
                assert np.array_equal(got, want), name
        # The frame's own id pass, depth and camera, by frame index (numpy ones too).
        assert np.array_equal(scene.instance_at(np.int64(k)), inst)
        assert scene.depth_at(k).shape == inst.shape and np.isfinite(scene.depth_at(k)).any()
        cam = scene.camera_at(k)
        assert cam == json.loads((scene.dir / f"camera_frame{k:03}.json").read_text())
        assert cam != scene.camera
    assert np.array_equal(scene.instance_at(), scene.instance)
    with pytest.raises(BallastError, match="no path frame 2"):
        scene.rgb(frame=2)
    with pytest.raises(BallastError, match="no path frame 2"):
        scene.depth_at(2)
    # The top view's radiance is finite and non-negative, one per lighting; a dataset without
    # EXRs says which key makes them; a one-channel reader refuses an RGB file instead of
    # reading its B.
    sun, overcast = scene.radiance("sun"), scene.radiance("overcast")
    assert np.isfinite(sun).all() and sun.min() >= 0 and sun.max() > 0
    assert not np.array_equal(sun, overcast)
    with pytest.raises(BallastError, match="outputs.rgb_exr = true"):
        Dataset(datasets["py"])[0].radiance()
    with pytest.raises(BallastError, match="3 channels"):
        ballast_synth._native.read_exr(str(scene.dir / "rgb_sun.exr"))
    den = BallastDetection(out, denoised=True)
    assert len(den) == 3 * (1 + 2)
    assert sum("_denoised_frame" in im["file_name"] for im in den.images) == 6


def test_threads_after_a_call_without_them_say_what_the_pool_has(datasets: Dict[str, Path], work: Path) -> None:
    """A process's pool is sized once: by the first call's ``threads``, else to all cores. A
    later call with another size gets an error that names the size it can pass, and that size
    works; ``threads=0`` is refused, as ``--threads 0`` is."""
    out = work / "threads"
    shutil.copytree(datasets["py"], out)
    script = f"""
import re, ballast_synth as bs
cfg, out = {str(work / "tiny.toml")!r}, {str(out)!r}
bs.generate(cfg, out=out, progress=False)
for bad in (0, 10_000):
    try:
        bs.generate(cfg, out=out, threads=bad, progress=False)
    except bs.BallastError as e:
        print("refused", bad, e)
try:
    bs.generate(cfg, out=out, threads=1, progress=False)
    had = 1
except bs.BallastError as e:
    m = re.search(r"already runs (\\d+) threads.*pass threads=(\\d+)", str(e))
    assert m and m.group(1) == m.group(2), str(e)
    had = int(m.group(1))
    bs.generate(cfg, out=out, threads=had, progress=False)
print("ran with", had)
"""
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "refused 0 threads 0: need at least one thread" in r.stdout, r.stdout
    assert "refused 10000 threads 10000: at most" in r.stdout, r.stdout
    assert "ran with" in r.stdout, r.stdout


def test_bad_files_and_keywords_raise_ballast_error_even_from_dataloader_workers(work: Path) -> None:
    """BallastError pickles (DataLoader workers and process pools carry it back, where an
    unpicklable one hangs the loader); malformed COCO files, a missing image and bad keywords
    are BallastErrors naming the file, record or keyword."""
    import pickle

    from torch.utils.data import DataLoader

    from ballast_synth.torch import CocoDetection, collate

    e = pickle.loads(pickle.dumps(BallastError("x.json: bad")))
    assert type(e) is BallastError and e.args == ("x.json: bad",)
    bad = work / "bad-coco.json"
    for text in ("{}", "[]", "{trunc", '{"images": [{"file_name": "a.png"}], "annotations": []}'):
        bad.write_text(text)
        with pytest.raises(BallastError, match="bad-coco.json"):
            CocoDetection(bad)
    im = {"id": 1, "file_name": "missing.png", "width": 8, "height": 8}
    bad.write_text(json.dumps({"images": [im], "annotations": [], "categories": [{"id": 1, "name": "b"}]}))
    loader = DataLoader(CocoDetection(bad), batch_size=1, num_workers=2, collate_fn=collate, timeout=120)
    with pytest.raises(BallastError, match="missing.png"):
        next(iter(loader))
    with pytest.raises(BallastError, match="resolution=-1"):
        ballast_synth.generate(work / "tiny.toml", out=work / "never", resolution=-1)
    with pytest.raises(BallastError, match="config dict"):
        ballast_synth.generate({"render": {"noise_threshold": float("nan")}}, out=work / "never")
    with pytest.raises(BallastError, match="empty path"):
        ballast_synth.generate(work / "tiny.toml", out="", progress=False)
    assert not (work / "never").exists()


def test_numpy_values_are_plain_values_and_bad_ones_are_named_by_their_key_path(
    datasets: Dict[str, Path], work: Path
) -> None:
    """A model's outputs and a notebook's configs hold numpy values: they read as the plain
    values they are. A value of the wrong type, a NaN or an unknown type is a BallastError
    naming the key path or the list item, not a bare TypeError or a path-less one."""
    import tomllib

    def numpy_typed(v: Any) -> Any:
        if isinstance(v, dict):
            return {k: numpy_typed(x) for k, x in v.items()}
        if isinstance(v, list) and v and all(isinstance(x, float) for x in v):
            return np.array(v)
        if isinstance(v, int) and not isinstance(v, bool):
            return np.int64(v)
        return v

    # The held-out set was made from this config as a plain dict, seed 4: the numpy-typed dict
    # is the same config (another would be refused as "made with another config"), so all its
    # scenes are complete already.
    report = ballast_synth.generate(
        numpy_typed(tomllib.loads((REPO / "tests" / "fixtures" / "tiny.toml").read_text())), out=datasets["held_out"], seed=np.uint64(4), progress=False
    )
    assert report["generated"] == [] and len(report["skipped"]) == 2, report
    never = work / "never"
    for config, key in (
        ({"render": {"spp": "many"}}, r"config dict: render\.spp: invalid type"),
        ({"annotate": {"oblique_views": [1]}}, r"config dict: annotate\.oblique_views: invalid type"),
        ({"render": {"noise_threshold": float("nan")}}, r"config dict: render\.noise_threshold: nan is not a finite"),
        ({"pile": {"container_m": [0.3, np.float32("inf")]}}, r"config dict: pile\.container_m\[1\]: inf"),
        ({"render": {"spp": object()}}, r"config dict: render\.spp: a object"),
    ):
        with pytest.raises(BallastError, match=key):
            ballast_synth.generate(config, out=never, progress=False)
    with pytest.raises(BallastError, match=r"spp=.*2\.5.*: must be a whole number"):
        ballast_synth.generate(None, out=never, spp=np.float64(2.5))
    assert not never.exists()

    gt = datasets["py"] / "coco" / "annotations.json"
    plain = [dict(a, score=1.0) for a in json.loads(gt.read_text())["annotations"]]
    as_numpy = [
        dict(a, bbox=np.array(a["bbox"]), score=np.float32(1.0), image_id=np.int64(a["image_id"])) for a in plain
    ]
    e = ballast_synth.evaluate(gt, as_numpy)
    assert e["stats"] == ballast_synth.evaluate(gt, plain)["stats"] and e["mAP"] == pytest.approx(1.0)
    assert e["dt"] is None
    with pytest.raises(BallastError, match=r"detections: \[1\]\.score: nan"):
        ballast_synth.evaluate(gt, [plain[0], dict(plain[1], score=float("nan"))])
    with pytest.raises(BallastError, match=r"detections: \[0\]\.bbox: invalid type"):
        ballast_synth.evaluate(gt, [dict(plain[0], bbox="wide")])
    with pytest.raises(BallastError, match="area_rng"):
        ballast_synth.evaluate(gt, plain, area_rng=(1.0, float("inf")))


def test_morph_gradation_and_evaluate_return_plain_dicts(datasets: Dict[str, Path], cli: Path) -> None:
    g = ballast_synth.gradation("fi23")
    assert g["name"] and abs(g["indices"]["fi_9_5"] - 23) < 1.0 and len(g["sieves"]) > 5
    with pytest.raises(BallastError, match="nonsense"):
        ballast_synth.gradation("nonsense")
    mesh = sorted((datasets["py"] / "scenes" / "s00000-fi7" / "meshes").glob("*.ply"))[0]
    m = ballast_synth.morph(mesh, unit="mm")
    r = subprocess.run([str(cli), "morph", str(mesh), "--unit", "mm", "--json"], capture_output=True, text=True, check=True)
    assert [m] == json.loads(r.stdout)
    assert m["triangles"] > 0 and m["morphology"]["volume"] > 0
    # The mesh says it is in metres: read in them whatever `unit`, reported in `unit`.
    in_m = ballast_synth.morph(mesh)
    assert in_m["unit"] == "m" and 0.002 < in_m["morphology"]["d_eq"] < 0.1
    assert in_m["morphology"]["volume"] == pytest.approx(m["morphology"]["volume"] * 1e-9, rel=1e-9)
    gt = datasets["py"] / "coco" / "annotations.json"
    coco = json.loads(gt.read_text())
    perfect = [dict(a, score=1.0) for a in coco["annotations"]]
    e = ballast_synth.evaluate(gt, perfect)
    assert e["mAP"] == pytest.approx(1.0) and e["F1"] == pytest.approx(1.0)
    with pytest.raises(BallastError, match="iou_type"):
        ballast_synth.evaluate(gt, perfect, iou_type="keypoints")
    # The image root keeps a name that is not UTF-8, byte for byte, and the root is itself.
    odd = os.fsdecode(b"/d/\xff/coco/a.json")
    assert os.fsencode(ballast_synth.image_root(odd)) == b"/d/\xff"
    assert ballast_synth.image_root("/") == Path("/")


def test_the_wheel_installs_the_command(tmp_path: Path) -> None:
    exe = Path(sys.executable).with_name("ballast-synth")
    r = subprocess.run([str(exe), "gradation", "show", "fi7", "--json"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout) == ballast_synth.gradation("fi7")
    r = subprocess.run([str(exe), "generate", "--config", str(tmp_path / "missing.toml")], capture_output=True, text=True)
    assert r.returncode == 1 and "missing.toml" in r.stderr and "panicked" not in r.stderr


def test_table3_trains_with_falling_loss_and_both_evaluators_agree(datasets: Dict[str, Path], work: Path) -> None:
    pytest.importorskip("torchvision")
    out = work / "table3"
    args = [
        sys.executable, str(REPO / "experiments" / "table3" / "train.py"),
        "--train", str(datasets["py"] / "coco" / "annotations.json"),
        "--test", str(datasets["held_out"] / "coco" / "annotations.json"),
        "--out", str(out), "--backbone", "resnet18", "--image-size", "96", "--batch-size", "2",
        "--lr", "0.005", "--workers", "2", "--checkpoint-every", "4", "--proposals", "200", "--rois-per-image", "64",
    ]
    r = subprocess.run(args + ["--iterations", "4"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-3000:]
    first = json.loads((out / "results.json").read_text())
    assert first["iterations"] == 4 and (out / "checkpoint.pt").is_file()
    assert first["evaluation"]["max_abs_difference"] <= 1e-6
    # Resume from the checkpoint for four more, evaluated at 300 detections an image (where
    # pycocotools' own stats[0] would be -1: it fixes AP at maxDets 100).
    resumed = args + ["--iterations", "8", "--resume", str(out / "checkpoint.pt"), "--max-dets", "300"]
    r = subprocess.run(resumed, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-3000:]
    res = json.loads((out / "results.json").read_text())
    losses = res["losses"]
    assert res["iterations"] == 8 and len(losses) == 8 and losses[:4] == first["losses"]
    assert np.mean(losses[-3:]) < np.mean(losses[:3]), losses
    ev = res["evaluation"]
    assert ev["detections"] > 0
    assert ev["max_abs_difference"] <= 1e-6 and "AR300" in ev["pycocotools"]["stats"]
    for k in ("mAP", "mAR", "F1"):
        assert abs(ev["ballast_synth"][k] - ev["pycocotools"][k]) <= 1e-6, k


def test_table3_weights_for_other_classes_load_with_fresh_class_heads(tmp_path: Path, capsys: Any) -> None:
    """COCO-pretrained weights (91 classes) start a one-class ballast model: everything but the
    class heads is loaded; weights of another backbone, or a --max-dets the recalls cannot take,
    are refused before any training."""
    pytest.importorskip("torchvision")
    import torch

    sys.path.insert(0, str(REPO / "experiments" / "table3"))
    try:
        import train
    finally:
        sys.path.pop(0)
    base = ["--train", "a.json", "--test", "b.json", "--out", str(tmp_path), "--backbone", "resnet18"]
    other = train.build_model(train.parse_args(base), 91)
    torch.save(other.state_dict(), tmp_path / "w91.pt")
    model = train.build_model(train.parse_args(base + ["--weights", str(tmp_path / "w91.pt")]), 2)
    mine, theirs = model.state_dict(), other.state_dict()
    assert "class heads (6 tensors) start fresh" in capsys.readouterr().err
    for k, v in mine.items():
        if k.startswith(train.CLASS_HEADS):
            assert v.shape != theirs[k].shape, k
        else:
            assert torch.equal(v, theirs[k]), k
    with pytest.raises(SystemExit, match="does not fit the resnet34 model"):
        train.build_model(train.parse_args(base + ["--weights", str(tmp_path / "w91.pt"), "--backbone", "resnet34"]), 2)
    with pytest.raises(SystemExit):
        train.parse_args(base + ["--max-dets", "10"])
    assert "--max-dets 10: must be above 10" in capsys.readouterr().err


def test_generate_releases_the_gil_while_it_runs(work: Path) -> None:
    import threading
    import time

    result: Dict[str, Any] = {}

    def run() -> None:
        t0 = time.monotonic()
        result["report"] = ballast_synth.generate(work / "tiny.toml", out=work / "gil", fi=[7], threads=2, progress=False)
        result["seconds"] = time.monotonic() - t0

    t = threading.Thread(target=run)
    t.start()
    ticks = 0
    while t.is_alive():
        # Each tick needs the GIL back; a held GIL would leave this loop stalled until the end.
        time.sleep(0.01)
        ticks += 1
    t.join()
    assert result["report"]["generated"] == ["s00000-fi7"]
    assert ticks >= 0.1 * result["seconds"] / 0.01, (ticks, result["seconds"])


def test_evaluate_stats_follow_cocoeval_and_name_the_recall_limits(datasets: Dict[str, Path]) -> None:
    """``stats`` is in ``COCOeval.stats`` order with the same values, and the three recalls are
    named by the limits they were taken at."""
    from pycocotools.coco import COCO
    from pycocotools.cocoeval import COCOeval

    gt = datasets["py"] / "coco" / "annotations.json"
    coco = json.loads(gt.read_text())
    # Every other annotation found, with a score, so the numbers are not all 1 or -1.
    dets = [dict(a, score=0.5 + 0.01 * (i % 7)) for i, a in enumerate(coco["annotations"]) if i % 2 == 0]
    for max_dets in [(1, 10, 100), (1, 5, 20)]:
        e = ballast_synth.evaluate(gt, dets, max_dets=max_dets)
        names = ["AP", "AP50", "AP75", "APs", "APm", "APl", *(f"AR{m}" for m in max_dets), "ARs", "ARm", "ARl"]
        assert list(e["stats"]) == names
        g = COCO(str(gt))
        ev = COCOeval(g, g.loadRes(dets), "segm")
        ev.params.maxDets = list(max_dets)
        ev.evaluate(), ev.accumulate(), ev.summarize()
        # pycocotools takes stats[0] at maxDets 100 whatever the limits; we at the largest, as
        # its precision array gives it (what train.py compares with).
        same = range(0 if max_dets[2] == 100 else 1, 12)
        assert [list(e["stats"].values())[i] for i in same] == pytest.approx([ev.stats[i] for i in same], abs=1e-12)
        p = ev.eval["precision"][:, :, :, 0, 2]
        assert e["stats"]["AP"] == pytest.approx(float(np.mean(p[p > -1])), abs=1e-12)
    with pytest.raises(BallastError, match="max_dets: expected three different"):
        ballast_synth.evaluate(gt, dets, max_dets=(10, 10, 100))


def test_readers_take_numpy_ids_and_name_the_faults_of_the_files(
    datasets: Dict[str, Path], work: Path, tmp_path: Path
) -> None:
    """Ids from the masks and point cloud are numpy integers; a damaged file is a BallastError
    naming it, never a KeyError, an overflow or an aborted process."""
    ds = Dataset(datasets["py"])
    s = ds[0]
    ids = np.unique(s.instance)
    v, f = s.mesh(ids[ids > 0][0])
    assert v.shape[1] == 3 and f.dtype == np.uint32
    assert s.mesh(int(ids[ids > 0][0]))[0].tolist() == v.tolist()
    assert [x.id for x in ds[0:2]] == ds.scene_ids[:2]
    with pytest.raises(BallastError, match="must be a str"):
        ds.scene(Path(ds.scene_ids[0]))  # type: ignore[arg-type]
    # An 8-bit id map reads as its values.
    Image.fromarray(np.arange(4, dtype=np.uint8).reshape(1, 4)).save(tmp_path / "l8.png")
    assert ballast_synth._native.read_gray16(str(tmp_path / "l8.png")).tolist() == [[0, 1, 2, 3]]
    # Absurd image sizes in a COCO file.
    for w, h in [(2**32 - 1, 2**32 - 1), (2**31, 2**31), (-1, 4)]:
        with pytest.raises(BallastError, match="image size|masks of"):
            ballast_synth.dataset.decode_masks([{"segmentation": {"size": [1, 1], "counts": [1]}}], w, h)
    # A scene's own coco.json names images from the dataset folder, as the dataset's does.
    part = datasets["py"] / "scenes" / ds.scene_ids[0] / "coco.json"
    assert ballast_synth.image_root(part) == datasets["py"]
    # Records with keys missing.
    broken = tmp_path / "broken"
    shutil.copytree(datasets["py"], broken)
    coco_path = broken / "coco" / "annotations.json"
    coco = json.loads(coco_path.read_text())
    first = next(im for im in coco["images"] if im["scene"] == ds.scene_ids[0])
    for a in coco["annotations"]:
        if a["image_id"] == first["id"]:
            del a["segmentation"]
    coco_path.write_text(json.dumps(coco))
    with pytest.raises(BallastError, match="annotations.json.*segmentation"):
        Dataset(broken)[0].masks(first["lighting"])
    del first["lighting"]
    coco_path.write_text(json.dumps(coco))
    with pytest.raises(BallastError, match="annotations.json.*lighting"):
        Dataset(broken)[0].lightings
    # A dataset whose scenes are still being made says what is missing.
    (broken / "dataset.json").unlink()
    with pytest.raises(BallastError, match="not finalized"):
        Dataset(broken)
