#!/usr/bin/env python3
"""The static race: `screwsplat splat` against OpenSplat (CPU) on the same
scenes, Gaussian counts, step counts and held-out views.

Scenes come from ../shared/peers/make_scene.py (boxes on a floor, 48 views,
an initial point cloud of N points), one folder per scene named
boxes_{W}x{H}_{N/1000}k. Both trainers start from that point cloud, keep
the Gaussian count fixed (no densification) and run the same number of
steps with SH degree 3 (raised every 1000 steps), D-SSIM weight 0.2 and the
full resolution from the first step. Every 8th view is held out of both
(OpenSplat gets a copy of the scene without them), and both outputs are
scored by the same code on those views (ours at the end of its run,
OpenSplat's PLY by `screwsplat splat --iterations 0`, which gives our own
PLY the in-run figure), so PSNR differences are the trainers', not the
renderers'.

Seconds per step are wall-clock over steps WINDOW..STEPS (our train log,
OpenSplat's timestamped `Step N` lines), peak memory is the process's
maximum resident set (`/usr/bin/time -v`).

OpenSplat is AGPL: it is built outside this repository (see
../shared/peers/README.md) and only its binary is given here.

usage: benches/static_race.py --scenes DIR --out DIR [--opensplat BIN]
       [--screwsplat BIN] [--steps 200] [--threads 1 2] [--only NAME ...]
"""
import argparse
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

SCENES = [
    f"boxes_{r}_{n}k" for r in ("160x120", "320x240") for n in (10, 50, 100)
]
TEST_EVERY = 8
WINDOW = 50


def peak_rss_mib(stderr: str):
    m = re.search(r"Maximum resident set size \(kbytes\): (\d+)", stderr)
    return int(m.group(1)) / 1024.0 if m else None


def held_out_psnr(screwsplat, scene, ply):
    out = subprocess.run(
        [screwsplat, "splat", str(scene), "--out", "/nonexistent", "--iterations", "0",
         "--init-ply", str(ply), "--test-every", str(TEST_EVERY), "-q"],
        capture_output=True, text=True, check=True).stdout
    m = re.search(r"PSNR ([0-9.]+) dB, SSIM ([0-9.]+)", out)
    return (float(m.group(1)), float(m.group(2))) if m else (None, None)


def run_ours(screwsplat, scene, out, steps, threads):
    cmd = ["/usr/bin/time", "-v", screwsplat, "splat", str(scene), "--out", str(out),
           "--init-ply", str(scene / "points.ply"), "--iterations", str(steps),
           "--densify-until", "0", "--test-every", str(TEST_EVERY),
           "--checkpoint-every", str(steps),
           "--threads", str(threads), "--force", "-q"]
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        raise RuntimeError(f"screwsplat failed on {scene}: {p.stderr[-2000:]}")
    rep = json.loads((out / "report.json").read_text())
    log = [json.loads(line) for line in (out / "train_log.jsonl").read_text().splitlines()]
    first = next(r for r in log if r["step"] >= WINDOW)
    last = log[-1]
    per_step = (last["seconds"] - first["seconds"]) / max(1, last["step"] - first["step"])
    st = rep["extra"]["static"]
    split = json.loads((out / "splat.json").read_text())
    return {
        "seconds_per_step": per_step,
        "psnr_db": st["test_psnr_db"],
        "ssim": st["test_ssim"],
        "peak_mib": peak_rss_mib(p.stderr),
        "gaussians": rep["gaussians"],
    }, split["test_views"]


def training_copy(scene, test_views, dest):
    """The scene without its held-out views, for OpenSplat."""
    dest.mkdir(parents=True, exist_ok=True)
    t = json.loads((scene / "transforms.json").read_text())
    held = set(test_views)
    t["frames"] = [f for f in t["frames"] if Path(f["file_path"]).stem not in held]
    for name in ("images", "points.ply"):
        link = dest / name
        if not link.exists():
            link.symlink_to((scene / name).resolve())
    (dest / "transforms.json").write_text(json.dumps(t, indent=1))
    return len(t["frames"])


def run_opensplat(opensplat, scene_copy, out, steps, threads):
    out.mkdir(parents=True, exist_ok=True)
    ply = out / "splat.ply"
    env = dict(os.environ, OMP_NUM_THREADS=str(threads))
    cmd = ["/usr/bin/time", "-v", opensplat, str(scene_copy), "-o", str(ply), "--cpu",
           "-n", str(steps), "--num-downscales", "0", "--warmup-length", str(steps + 1),
           "--keep-crs", "-s", "-1"]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    stamps = {}
    for line in p.stdout:
        m = re.match(r"Step (\d+):", line)
        if m:
            stamps[int(m.group(1))] = time.monotonic()
    stderr = p.stderr.read()
    if p.wait() != 0:
        raise RuntimeError(f"opensplat failed on {scene_copy}: {stderr[-2000:]}")
    a, b = WINDOW, max(stamps)
    per_step = (stamps[b] - stamps[a]) / max(1, b - a)
    return {"seconds_per_step": per_step, "peak_mib": peak_rss_mib(stderr)}, ply


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenes", required=True, type=Path)
    ap.add_argument("--out", required=True, type=Path)
    ap.add_argument("--opensplat")
    ap.add_argument("--screwsplat", default=str(Path(__file__).resolve().parents[1]
                                                / "target/release/screwsplat"))
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--only", nargs="+", default=SCENES)
    a = ap.parse_args()
    if a.steps <= WINDOW:
        sys.exit(f"--steps {a.steps}: must exceed the timing window's start, {WINDOW}")
    rows = []
    for name in a.only:
        scene = a.scenes / name
        if not (scene / "transforms.json").is_file():
            sys.exit(f"{scene}: no transforms.json (make it with make_scene.py)")
        for t in a.threads:
            ours, test_views = run_ours(a.screwsplat, scene, a.out / f"ours_{t}" / name,
                                        a.steps, t)
            row = {"scene": name, "threads": t, "steps": a.steps, "ours": ours}
            if a.opensplat:
                copy = a.out / "opensplat_scenes" / name
                row["train_views"] = training_copy(scene, test_views, copy)
                peer, ply = run_opensplat(a.opensplat, copy, a.out / f"opensplat_{t}" / name,
                                          a.steps, t)
                peer["psnr_db"], peer["ssim"] = held_out_psnr(a.screwsplat, scene, ply)
                row["opensplat"] = peer
            rows.append(row)
            print(json.dumps(row), flush=True)
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "race.json").write_text(json.dumps(rows, indent=1))
    print("\n| scene | threads | ours s/step | OpenSplat s/step | speed-up | ours PSNR | "
          "OpenSplat PSNR | ours peak MiB | OpenSplat peak MiB |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        o, p = r["ours"], r.get("opensplat", {})
        f = lambda v, d: "-" if v is None else f"{v:.{d}f}"
        sp = p.get("seconds_per_step")
        print(f"| {r['scene']} | {r['threads']} | {o['seconds_per_step']:.4f} | {f(sp, 4)} | "
              f"{f(sp / o['seconds_per_step'] if sp else None, 1)} | {f(o['psnr_db'], 2)} | "
              f"{f(p.get('psnr_db'), 2)} | {f(o['peak_mib'], 0)} | {f(p.get('peak_mib'), 0)} |")


if __name__ == "__main__":
    main()
