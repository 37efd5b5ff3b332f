"""Loads a URDF in MuJoCo, drives each joint to a value, steps the
simulation and reports where each link puts its mesh's vertices.

usage: check_urdf.py SPEC.json OUT.json

SPEC.json: {"urdf": path, "checks": [{"joint", "value", "link",
"local_obj" (the link's mesh, in the link's frame), "expected" (world
positions of its vertices, in order)}]}. OUT.json gets the load time and,
per check, the largest distance between where MuJoCo puts a vertex and
where it is expected.
"""

import json
import sys
import time

import mujoco
import numpy as np


def obj_vertices(path):
    with open(path) as f:
        return np.array(
            [[float(w) for w in line.split()[1:4]] for line in f if line.startswith("v ")]
        )


def main() -> None:
    with open(sys.argv[1]) as f:
        spec = json.load(f)
    start = time.perf_counter()
    model = mujoco.MjModel.from_xml_path(spec["urdf"])
    load = time.perf_counter() - start
    # Kinematics only: no gravity, so a driven joint stays where it is put.
    model.opt.gravity[:] = 0.0
    out = {"load_seconds": load, "bodies": int(model.nbody), "joints": int(model.njnt), "checks": []}
    for c in spec["checks"]:
        data = mujoco.MjData(model)
        j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, c["joint"])
        b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, c["link"])
        if j < 0 or b < 0:
            raise SystemExit(f"{c['joint']} or {c['link']} is not in the MuJoCo model")
        data.qpos[model.jnt_qposadr[j]] = c["value"]
        data.qvel[:] = 0.0
        mujoco.mj_forward(model, data)
        for _ in range(10):
            mujoco.mj_step(model, data)
        local = obj_vertices(c["local_obj"])
        world = data.xpos[b] + local @ data.xmat[b].reshape(3, 3).T
        expected = np.array(c["expected"])
        err = float(np.max(np.linalg.norm(world - expected, axis=1)))
        out["checks"].append(
            {"joint": c["joint"], "value": c["value"], "max_error": err,
             "qpos": float(data.qpos[model.jnt_qposadr[j]])}
        )
    with open(sys.argv[2], "w") as f:
        json.dump(out, f)


if __name__ == "__main__":
    main()
