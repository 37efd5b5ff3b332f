"""Writes a COLMAP sparse model with pycolmap, COLMAP's own bindings: the
independent writer the reader is tested against.

usage: write_model.py SPEC.json OUT_DIR

SPEC.json: {"cameras": [{"id", "model", "width", "height", "params"}],
"images": [{"id", "camera_id", "name", "qvec" (w, x, y, z), "tvec"}],
"points": [{"xyz", "rgb"}]}. OUT_DIR gets text/ and binary/.
"""

import json
import os
import sys

import numpy as np
import pycolmap


def main() -> None:
    spec_path, out = sys.argv[1], sys.argv[2]
    with open(spec_path) as f:
        spec = json.load(f)
    rec = pycolmap.Reconstruction()
    for c in spec["cameras"]:
        cam = pycolmap.Camera(
            model=c["model"],
            width=c["width"],
            height=c["height"],
            params=c["params"],
            camera_id=c["id"],
        )
        rec.add_camera_with_trivial_rig(cam)
    for im in spec["images"]:
        w, x, y, z = im["qvec"]
        pose = pycolmap.Rigid3d(
            pycolmap.Rotation3d(np.array([x, y, z, w])), np.array(im["tvec"])
        )
        image = pycolmap.Image(
            name=im["name"], camera_id=im["camera_id"], image_id=im["id"]
        )
        rec.add_image_with_trivial_frame(image, pose)
    for p in spec["points"]:
        rec.add_point3D(
            np.array(p["xyz"], dtype=float),
            pycolmap.Track(),
            np.array(p["rgb"], dtype=np.uint8),
        )
    for kind in ("text", "binary"):
        d = os.path.join(out, kind)
        os.makedirs(d, exist_ok=True)
        (rec.write_text if kind == "text" else rec.write_binary)(d)


if __name__ == "__main__":
    main()
