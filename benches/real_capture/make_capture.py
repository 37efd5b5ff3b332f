#!/usr/bin/env python3
"""Turn a render of render_capture.py into what a user brings from a real
capture, and run structure from motion on it as a user would.

    make_capture.py RENDER OUT

RENDER is render_capture.py's output (the official layout and room.json).
OUT gets

* images/config_<k>/image_<v>.jpg: the photos, one folder per configuration
  (JPEG, quality 95, no alpha: what a camera gives);
* masks/config_<k>/image_<v>.jpg.png: object masks (what SAM would give):
  the pixels whose rendered depth is nearer than the room and the floor of
  room.json along the pixel's ray, by a margin that grows with the depth
  (the room sphere is drawn with facets up to 2 cm inside the true one);
* sparse/0: COLMAP's model of all photos at once (Debian's colmap, CPU SIFT,
  one SIMPLE_RADIAL camera, at most 2048 features a photo, exhaustive matching, the incremental mapper);
  the static room and base anchor one frame for every configuration;
* truth/: gt.json and the true camera centres, for score.py only; the fit
  never reads them.

Needs numpy, Pillow and the colmap binary.
"""

import json
import os
import shutil
import sqlite3
import struct
import subprocess
import sys
import time

import numpy as np
from PIL import Image

MASK_MARGIN = (0.005, 0.012)  # units, plus units per unit of depth
# COLMAP's default of 8192 makes CPU matching of 80 photos take most of an
# hour; 2048 per photo register every photo here.
MAX_FEATURES = 2048


def run(cmd, log):
    t = time.time()
    with open(log, "a") as f:
        f.write("$ " + " ".join(cmd) + "\n")
        f.flush()
        subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT, check=True)
    return time.time() - t


def background_depth(k, c2w, width, height, room):
    """Planar depth of the room sphere and the floor square per pixel."""
    jj, ii = np.mgrid[0:height, 0:width]
    dc = np.stack([(ii + 0.5 - k[0, 2]) / k[0, 0], (jj + 0.5 - k[1, 2]) / k[1, 1], np.ones(ii.shape)], -1)
    d = dc @ c2w[:3, :3].T
    o = c2w[:3, 3]
    a = (d * d).sum(-1)
    b = d @ o
    c = o @ o - room["room_radius"] ** 2
    depth = (-b + np.sqrt(np.maximum(b * b - a * c, 0.0))) / a
    if room.get("floor_z") is not None:
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (room["floor_z"] - o[2]) / d[..., 2]
        hit = o[:2] + t[..., None] * d[..., :2]
        half = room["floor_size"] / 2.0
        on = (t > 0) & (np.abs(hit) <= half).all(-1)
        depth = np.where(on, np.minimum(depth, t), depth)
    return depth


def set_calibrated_camera(db, k, width, height):
    """Every photo to one PINHOLE camera with intrinsics k, as known."""
    con = sqlite3.connect(db)
    params = struct.pack("4d", k[0, 0], k[1, 1], k[0, 2], k[1, 2])
    con.execute("DELETE FROM cameras")
    con.execute("INSERT INTO cameras (camera_id, model, width, height, params, prior_focal_length) "
                "VALUES (1, 1, ?, ?, ?, 1)", (width, height, params))
    con.execute("UPDATE images SET camera_id = 1")
    con.commit()
    con.close()


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    src, out = sys.argv[1], sys.argv[2]
    if os.path.exists(out):
        sys.exit(f"{out} exists; remove it first")
    os.makedirs(os.path.join(out, "truth"))
    shutil.copyfile(os.path.join(src, "gt.json"), os.path.join(out, "truth", "gt.json"))
    room = json.load(open(os.path.join(src, "room.json")))
    centres = {}
    configs = sorted(int(k) for k in os.listdir(os.path.join(src, "train")))
    for k in configs:
        d = os.path.join(src, "train", str(k))
        cfg = f"config_{k}"
        os.makedirs(os.path.join(out, "images", cfg))
        os.makedirs(os.path.join(out, "masks", cfg))
        for name in sorted(os.listdir(os.path.join(d, "images"))):
            stem = name[:-4]
            rgb = Image.open(os.path.join(d, "images", name)).convert("RGB")
            photo = f"{cfg}/{stem}.jpg"
            rgb.save(os.path.join(out, "images", photo), quality=95)
            depth = np.asarray(Image.open(os.path.join(d, "depths", stem.replace("image", "depth") + ".png")))
            depth = depth.astype(np.float64) / 1000.0
            w2c = np.load(os.path.join(d, "extrinsics", stem + ".npy"))
            k = np.load(os.path.join(d, "intrinsic.npy"))
            far = background_depth(k, np.linalg.inv(w2c), rgb.size[0], rgb.size[1], room)
            margin = MASK_MARGIN[0] + MASK_MARGIN[1] * far
            mask = ((depth > 0) & (depth < far - margin)).astype(np.uint8) * 255
            Image.fromarray(mask).save(os.path.join(out, "masks", photo + ".png"))
            centres[photo] = (-w2c[:3, :3].T @ w2c[:3, 3]).tolist()
    with open(os.path.join(out, "truth", "camera_centres.json"), "w") as f:
        json.dump(centres, f, indent=1)

    log = os.path.join(out, "colmap.log")
    db = os.path.join(out, "database.db")
    images = os.path.join(out, "images")
    times = {}
    times["features"] = run(["colmap", "feature_extractor", "--database_path", db, "--image_path", images,
                             "--ImageReader.single_camera", "1", "--ImageReader.camera_model", "PINHOLE",
                             "--SiftExtraction.use_gpu", "0",
                             "--SiftExtraction.max_num_features", str(MAX_FEATURES)], log)
    k = np.load(os.path.join(src, "train", str(configs[0]), "intrinsic.npy"))
    width, height = rgb.size
    set_calibrated_camera(db, k, width, height)
    times["matching"] = run(["colmap", "exhaustive_matcher", "--database_path", db,
                             "--SiftMatching.use_gpu", "0"], log)
    fixed = ["--Mapper.ba_refine_focal_length", "0", "--Mapper.ba_refine_principal_point", "0",
             "--Mapper.ba_refine_extra_params", "0"]
    first = os.path.join(out, "first")
    os.makedirs(first)
    listing = os.path.join(out, "first_configuration.txt")
    with open(listing, "w") as f:
        f.write("\n".join(n for n in sorted(centres) if n.startswith(f"config_{configs[0]}/")) + "\n")
    times["mapping_first"] = run(["colmap", "mapper", "--database_path", db, "--image_path", images,
                                  "--output_path", first, "--image_list_path", listing] + fixed, log)
    sparse = os.path.join(out, "sparse", "0")
    os.makedirs(sparse)
    times["registering"] = run(["colmap", "image_registrator", "--database_path", db,
                                "--input_path", os.path.join(first, "0"), "--output_path", sparse] + fixed, log)
    times["bundle_adjustment"] = run(["colmap", "bundle_adjuster", "--input_path", sparse, "--output_path", sparse,
                                      "--BundleAdjustment.refine_focal_length", "0",
                                      "--BundleAdjustment.refine_principal_point", "0",
                                      "--BundleAdjustment.refine_extra_params", "0"], log)
    times["first_models"] = sorted(os.listdir(first))
    with open(os.path.join(out, "truth", "colmap_times.json"), "w") as f:
        json.dump(times, f, indent=1)
    print(json.dumps(times))


if __name__ == "__main__":
    main()
