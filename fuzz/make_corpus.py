#!/usr/bin/env python3
"""Writes the seed inputs of every fuzz target into a folder per target (stdlib only).

Seeds come from small hand-written files in each format (the shapes the unit tests use) and
from a generated dataset and library, trimmed so each seed stays a few kB (libFuzzer mutates
small inputs much faster). The committed corpora under fuzz/corpus/ are these seeds grown by
fuzzing and then minimised with `cargo fuzz cmin`; this script is how they were started:

    ballast-synth generate --config CFG --out DS        # e.g. target/seeds/cfg.toml, see README
    ballast-synth shapes build --count 2 --out LIB0
    ballast-synth shapes import LIB0/hulls/*.ply --unit m --out LIB
    python3 fuzz/make_corpus.py --dataset DS --library LIB --out target/fuzz-seeds
"""

import argparse
import json
import os
import struct
import zlib

SEP = b"\n%%ballast-fuzz-part%%\n"  # fuzz/src/lib.rs PART_SEPARATOR

CUBE_V = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)]
CUBE_Q = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]
CUBE_T = [t for q in CUBE_Q for t in ((q[0], q[1], q[2]), (q[0], q[2], q[3]))]


def obj_seeds():
    tri = "".join(f"v {x} {y} {z}\n" for x, y, z in CUBE_V)
    tri += "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in CUBE_T)
    quad = "# quads, v/vt/vn refs\nmtllib x.mtl\no cube\n"
    quad += "".join(f"v {x}.0 {y}e0 {z}\nvt 0 0\nvn 0 0 1\n" for x, y, z in CUBE_V)
    quad += "".join(
        "f " + " ".join(f"{i + 1}/{i + 1}/{i + 1}" for i in q) + "\n" for q in CUBE_Q
    )
    rel = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf -4 -2 -3\nf -4 -3 -1\nf -4 -1 -2\nf -3 -2 -1\n"
    return {"cube_tri.obj": tri, "cube_quad.obj": quad, "tetra_negative.obj": rel}


def ply_header(fmt, nv, nf, vtype="float", ltype="uchar", itype="int"):
    return (
        f"ply\nformat {fmt} 1.0\ncomment seed\nelement vertex {nv}\n"
        f"property {vtype} x\nproperty {vtype} y\nproperty {vtype} z\n"
        f"element face {nf}\nproperty list {ltype} {itype} vertex_indices\nend_header\n"
    ).encode()


def ply_seeds():
    asc = ply_header("ascii", 8, 12)
    asc += "".join(f"{x} {y} {z}\n" for x, y, z in CUBE_V).encode()
    asc += "".join(f"3 {a} {b} {c}\n" for a, b, c in CUBE_T).encode()
    quads = ply_header("ascii", 8, 6, "double", "uchar", "uint")
    quads += "".join(f"{x} {y} {z}\n" for x, y, z in CUBE_V).encode()
    quads += "".join("4 " + " ".join(map(str, q)) + "\n" for q in CUBE_Q).encode()
    out = {"cube_ascii.ply": asc, "cube_quads_ascii.ply": quads}
    for fmt, e in (("binary_little_endian", "<"), ("binary_big_endian", ">")):
        b = ply_header(fmt, 8, 12)
        b += b"".join(struct.pack(e + "fff", *p) for p in CUBE_V)
        b += b"".join(struct.pack(e + "Biii", 3, *t) for t in CUBE_T)
        out[f"cube_{fmt}.ply"] = b
    return out


def stl_seeds():
    asc = "solid cube\n"
    for a, b, c in CUBE_T:
        asc += "facet normal 0 0 0\n outer loop\n"
        for i in (a, b, c):
            asc += "  vertex {} {} {}\n".format(*CUBE_V[i])
        asc += " endloop\nendfacet\n"
    asc += "endsolid cube\n"
    binary = b"binary seed".ljust(80, b"\0") + struct.pack("<I", len(CUBE_T))
    for a, b, c in CUBE_T:
        binary += struct.pack("<3f", 0, 0, 0)
        for i in (a, b, c):
            binary += struct.pack("<3f", *CUBE_V[i])
        binary += b"\0\0"
    return {"cube_ascii.stl": asc, "cube_binary.stl": binary}


def gradation_seeds():
    return {
        "table.toml": 'name = "site-A"\nsieves_mm = [63.5, 50.8, 38.1, 25.4, 19.0, 9.5, 4.75, 0.075]\n'
        "passing   = [100, 95, 60, 25, 10, 5, 3, 1]\n",
        "fouled.toml": 'clean = "arema4a"\nfouled_to_fi = 25\nfines_talbot_exponent = 0.5\n',
        "preset_name": "fi23",
        "mix_name": "arema4a+fi25+talbot0.4",
    }


def via_seeds():
    regions = [
        {"shape_attributes": {"name": "polygon", "all_points_x": [2, 30, 12], "all_points_y": [3, 5, 40]},
         "region_attributes": {"type": "rock"}},
        {"shape_attributes": {"name": "rect", "x": 5, "y": 6, "width": 10, "height": 7},
         "region_attributes": {"type": "fines"}},
        {"shape_attributes": {"name": "circle", "cx": 30, "cy": 20, "r": 6}, "region_attributes": {}},
        {"shape_attributes": {"name": "ellipse", "cx": 40, "cy": 30, "rx": 8, "ry": 4, "theta": 0.5},
         "region_attributes": {"type": "rock"}},
        {"shape_attributes": {"name": "polyline", "all_points_x": [1, 9, 9, 1], "all_points_y": [1, 1, 9, 9]},
         "region_attributes": {"type": "rock"}},
    ]
    img_a = {"filename": "a.png", "size": 123, "regions": regions, "file_attributes": {}}
    img_b = {"filename": "b.tif", "size": 7, "regions": {"0": regions[0], "1": regions[1]}}
    project = {
        "_via_settings": {},
        "_via_img_metadata": {"a.png123": img_a, "b.tif7": img_b},
        "_via_image_id_list": ["a.png123", "b.tif7"],
    }
    export = {"a.png123": img_a}
    return {
        "project_polygons": b"\x03" + json.dumps(project).encode(),
        "project_rle": b"\x00" + json.dumps(project).encode(),
        "region_export": b"\x01" + json.dumps(export).encode(),
    }


def polygon_gt():
    return {
        "images": [{"id": 1, "file_name": "a.png", "width": 40, "height": 30}],
        "categories": [{"id": 1, "name": "ballast"}, {"id": 2, "name": "fines"}],
        "annotations": [
            {"id": 1, "image_id": 1, "category_id": 1, "segmentation": [[2, 2, 20, 3, 10, 25]],
             "area": 200.0, "bbox": [2, 2, 18, 23], "iscrowd": 0},
            {"id": 2, "image_id": 1, "category_id": 2,
             "segmentation": {"size": [30, 40], "counts": [100, 30, 1070]},
             "area": 30.0, "bbox": [3, 10, 1, 30], "iscrowd": 1},
        ],
    }


def eval_seeds(dataset):
    out = {}
    gt = polygon_gt()
    dts = [
        {"image_id": 1, "category_id": 1, "segmentation": [[3, 2, 19, 3, 10, 24]], "score": 0.9,
         "bbox": [3, 2, 16, 22]},
        {"image_id": 1, "category_id": 2, "bbox": [2, 9, 3, 20], "score": 0.4},
    ]
    out["polygons"] = json.dumps(gt).encode() + SEP + json.dumps(dts).encode()
    out["results_as_coco"] = json.dumps(gt).encode() + SEP + json.dumps(
        {"images": gt["images"], "categories": gt["categories"],
         "annotations": [dict(d, id=i + 1) for i, d in enumerate(dts)]}).encode()
    if dataset:
        ds = json.load(open(os.path.join(dataset, "coco", "annotations.json")))
        ds["annotations"] = ds["annotations"][:6]
        det = [dict(a, score=0.1 * (i + 1)) for i, a in enumerate(ds["annotations"][:4])]
        out["generated"] = json.dumps(ds).encode() + SEP + json.dumps(det).encode()
    return out


def rle_seeds(dataset):
    # rle target input: arbitrary's (h: u32, w: u32, counts: String) = 4 + 4 bytes LE, then text.
    out = {
        "small": struct.pack("<II", 4, 5) + b"52203",
        "empty": struct.pack("<II", 0, 0) + b"",
    }
    if dataset:
        ds = json.load(open(os.path.join(dataset, "coco", "annotations.json")))
        for i, a in enumerate(ds["annotations"][:3]):
            h, w = a["segmentation"]["size"]
            out[f"generated_{i}"] = struct.pack("<II", h, w) + a["segmentation"]["counts"].encode()
    return out


def png(w, h, rgb=False):
    if rgb:
        raw = b"".join(b"\0" + b"".join(bytes([x % 3, y % 2, 0]) for x in range(w)) for y in range(h))
    else:
        raw = b"".join(b"\0" + bytes((x // 4 + y // 4) % 6 for x in range(w)) for y in range(h))

    def chunk(t, d):
        return struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d) & 0xFFFFFFFF)

    ihdr = struct.pack(">IIBBBBB", w, h, 8, 2 if rgb else 0, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b"")


def label_seeds(dataset, assets):
    # label_map input: first byte % 4 picks .png / .tif / .tiff / .PNG.
    out = {
        "grey8.png": b"\x00" + png(16, 12),
        "rgb8.png": b"\x03" + png(8, 8, rgb=True),
        "grey8.tif": b"\x01" + open(os.path.join(assets, "b.tif"), "rb").read(),
        "grey32.tif": b"\x02" + open(os.path.join(assets, "c32.tif"), "rb").read(),
    }
    if dataset:
        for root, _, files in os.walk(os.path.join(dataset, "scenes")):
            if "instance.png" in files:
                out["generated_instance.png"] = b"\x00" + open(os.path.join(root, "instance.png"), "rb").read()
                break
    return out


# A TIFF-structured EXIF block holding one entry: orientation 6 (shown turned a quarter).
EXIF_TIFF = b"MM\0*\0\0\0\x08\0\x01\x01\x12\0\x03\0\0\0\x01\0\x06\0\0\0\0\0\0"


def photo_seeds(assets):
    # photo input: the file itself; a PNG, Pillow's baseline and progressive JPEGs, and a
    # JPEG (APP1) and a PNG (eXIf) that say they are shown turned.
    out = {"a.png": png(16, 12), "rgb.png": png(8, 8, rgb=True)}
    for name in ["a.png", "p.jpg", "p_prog.jpg"]:
        out["asset_" + name] = open(os.path.join(assets, name), "rb").read()
    jpg = out["asset_p.jpg"]
    app1 = b"Exif\0\0" + EXIF_TIFF
    out["turned.jpg"] = jpg[:2] + b"\xff\xe1" + struct.pack(">H", len(app1) + 2) + app1 + jpg[2:]
    p = png(8, 8)
    after_ihdr = 8 + 4 + 4 + 13 + 4  # readers take eXIf before the image data
    exif = struct.pack(">I", len(EXIF_TIFF)) + b"eXIf" + EXIF_TIFF
    exif += struct.pack(">I", zlib.crc32(b"eXIf" + EXIF_TIFF) & 0xFFFFFFFF)
    out["turned.png"] = p[:after_ihdr] + exif + p[after_ihdr:]
    return out


def scene_seeds(dataset):
    if not dataset:
        return {}
    for root, _, files in os.walk(os.path.join(dataset, "scenes")):
        if "scene.json" in files:
            break
    else:
        return {}
    scene = json.load(open(os.path.join(root, "scene.json")))
    scene["particles"] = scene["particles"][:3]
    for p in scene["particles"]:
        p.pop("morphology", None)
    pile = scene["pile"]
    pile["small_particles"] = pile.get("small_particles", [])[:2]
    grains = open(os.path.join(root, "grains.bin"), "rb").read()
    keep = 4
    grains = grains[:8] + struct.pack("<Q", keep) + grains[16:16 + 24 * keep]
    text = json.dumps(scene, separators=(",", ":")).encode()
    return {"with_grains": text + SEP + grains, "no_grains": text}


def library_seeds(library):
    if not library:
        return {}
    lib = json.load(open(os.path.join(library, "library.json")))
    first = lib["shapes"][0]
    mesh = open(os.path.join(library, first["mesh"]), "rb").read()
    hull = open(os.path.join(library, first["hull"]), "rb").read()
    first["mesh"], first["hull"] = "meshes/a.ply", "hulls/a.ply"
    lib["shapes"] = [first]
    text = json.dumps(lib, separators=(",", ":")).encode()
    return {"one_shape": text + SEP + mesh + SEP + hull}


def config_seeds(dataset, repo):
    small = (
        b'seed = 1\ngradations = ["fi7", "arema4a+fi25", '
        b"{ sieves_mm = [50, 25, 9.5], passing = [100, 40, 2] }]\n"
        b'[library]\nsource = "builtin"\ncount = 3\n'
        b'[render]\nresolution = 64\nspp = 2\nlightings = ["sun", "overcast"]\n'
    )
    out = {"empty.toml": b"", "small.toml": small}
    for name in ("dense.toml", "paper.toml"):
        p = os.path.join(repo, "bench", "paper-spec", name)
        if os.path.exists(p):
            out[name] = open(p, "rb").read()
    if dataset:
        out["generated.toml"] = open(os.path.join(dataset, "config.toml"), "rb").read()
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", help="a generated dataset folder")
    ap.add_argument("--library", help="a small library folder (shapes import of hulls)")
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    here = os.path.dirname(os.path.abspath(__file__))
    repo = os.path.dirname(here)
    seeds = {
        "obj": obj_seeds(),
        "ply": ply_seeds(),
        "stl": stl_seeds(),
        "config": config_seeds(a.dataset, repo),
        "gradation": gradation_seeds(),
        "via": via_seeds(),
        "coco_eval": eval_seeds(a.dataset),
        "coco_eval_structured": {"bytes": bytes(range(256))},
        "rle": rle_seeds(a.dataset),
        "label_map": label_seeds(a.dataset, os.path.join(here, "assets")),
        "photo": photo_seeds(os.path.join(here, "assets")),
        "saved_scene": scene_seeds(a.dataset),
        "library": library_seeds(a.library),
    }
    for target, files in seeds.items():
        d = os.path.join(a.out, target)
        os.makedirs(d, exist_ok=True)
        for name, data in files.items():
            with open(os.path.join(d, name), "wb") as f:
                f.write(data.encode() if isinstance(data, str) else data)
        print(f"{target}: {len(files)} seeds")


if __name__ == "__main__":
    main()
