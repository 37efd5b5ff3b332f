#!/usr/bin/env python3
"""Score a fit of a make_capture.py capture against the render's truth.

    score.py CAPTURE RUN

The fit reports its joints in the capture's frame (report.json,
capture_joints), which is COLMAP's: arbitrary origin, rotation and scale.
The similarity from COLMAP's camera centres to the true ones (Umeyama's
least squares) takes them to the render's world, where gt.json is. Prints
one JSON object: joints found and true, per true joint its matched joint's
type, axis error (degrees), position error (mm, revolute: the true point's
distance to the recovered line), mean joint-value error over the
configurations relative to the first (degrees or mm), and how well the
camera centres fit the similarity (mm).

Needs numpy and pycolmap.
"""

import json
import math
import os
import sys

import numpy as np
import pycolmap


def umeyama(src, dst):
    mu_s, mu_d = src.mean(0), dst.mean(0)
    xs, xd = src - mu_s, dst - mu_d
    cov = xd.T @ xs / len(src)
    u, d, vt = np.linalg.svd(cov)
    e = np.eye(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        e[2, 2] = -1
    r = u @ e @ vt
    s = np.trace(np.diag(d) @ e) / xs.var(0).sum()
    return s, r, mu_d - s * r @ mu_s


def centre(image):
    if hasattr(image, "projection_center"):
        return np.asarray(image.projection_center())
    return np.asarray(image.cam_from_world.inverse().translation)


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    cap, run = sys.argv[1], sys.argv[2]
    truth = json.load(open(os.path.join(cap, "truth", "camera_centres.json")))
    gt = json.load(open(os.path.join(cap, "truth", "gt.json")))
    rec = pycolmap.Reconstruction(os.path.join(cap, "sparse", "0"))
    names = [im.name for im in rec.images.values()]
    src = np.array([centre(im) for im in rec.images.values()])
    dst = np.array([truth[n] for n in names])
    s, r, t = umeyama(src, dst)
    resid = np.linalg.norm((s * (r @ src.T)).T + t - dst, axis=1) * 1000.0
    report = json.load(open(os.path.join(run, "report.json")))
    found = []
    for j in report.get("capture_joints", []):
        a = r @ np.asarray(j["axis"])
        a /= np.linalg.norm(a)
        o = s * r @ np.asarray(j["origin"]) + t
        scale = s if j["type"] == "prismatic" else 1.0
        found.append({"type": j["type"], "axis": a, "origin": o,
                      "values": np.asarray(j["angles"]) * scale, "weak": j.get("weak", False)})
    true = [j for j in gt["joints"] if j.get("articulated", True)]
    out = {"registered_images": len(names), "images": len(truth),
           "camera_fit_mm": {"median": float(np.median(resid)), "max": float(resid.max())},
           "joints_found": len(found), "joints_true": len(true), "weak": sum(f["weak"] for f in found),
           "matches": []}
    for g in true:
        ga = np.asarray(g["axis"]) / np.linalg.norm(g["axis"])
        same = [f for f in found if f["type"] == g["type"]]
        if not same:
            out["matches"].append({"true": g["name"], "found": None})
            continue
        f = max(same, key=lambda f: abs(float(f["axis"] @ ga)))
        dot = float(f["axis"] @ ga)
        axis_deg = math.degrees(math.acos(min(1.0, abs(dot))))
        gv = np.asarray(g["train_values"])
        dv_true = gv - gv[0]
        dv = (f["values"] - f["values"][0]) * (1.0 if dot >= 0 else -1.0)
        m = {"true": g["name"], "type": g["type"], "axis_deg": axis_deg}
        if g["type"] == "revolute":
            p = np.asarray(g["point"]) - f["origin"]
            m["position_mm"] = float(np.linalg.norm(p - (p @ f["axis"]) * f["axis"])) * 1000.0
            m["value_error_deg"] = float(np.degrees(np.abs(dv - dv_true)[1:].mean()))
        else:
            m["value_error_mm"] = float(np.abs(dv - dv_true)[1:].mean()) * 1000.0
        m["weak"] = bool(f["weak"])
        out["matches"].append(m)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
