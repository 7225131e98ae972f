#!/usr/bin/env python3
"""Checks that every .ply in a folder opens in trimesh with the expected content.

Usage: check_ply_trimesh.py FOLDER

Each NAME.ply has a sidecar NAME.json written by the Rust test
`ply_opens_in_trimesh` (tests/ply_obj.rs):
    {"vertices": int, "faces": int, "first_vertex": [x, y, z]}
trimesh must load the file (process=False, so no vertex merging) with that
many vertices and faces and the same first vertex (to 1e-6 m). Prints one
line per file and exits 1 if any check fails, 2 if the folder holds no .ply.
"""
import json
import pathlib
import sys

import numpy as np
import trimesh


def check(ply: pathlib.Path) -> list[str]:
    expected = json.loads(ply.with_suffix(".json").read_text())
    loaded = trimesh.load(str(ply), process=False)
    vertices = np.asarray(loaded.vertices)
    faces = np.asarray(getattr(loaded, "faces", np.zeros((0, 3))))
    problems = []
    if len(vertices) != expected["vertices"]:
        problems.append(f"{len(vertices)} vertices, expected {expected['vertices']}")
    if len(faces) != expected["faces"]:
        problems.append(f"{len(faces)} faces, expected {expected['faces']}")
    if len(vertices) and not np.allclose(vertices[0], expected["first_vertex"], atol=1e-6, rtol=0):
        problems.append(f"first vertex {vertices[0].tolist()}, expected {expected['first_vertex']}")
    return problems


def main() -> int:
    folder = pathlib.Path(sys.argv[1])
    plys = sorted(folder.glob("*.ply"))
    if not plys:
        print(f"no .ply files in {folder}")
        return 2
    failed = 0
    for ply in plys:
        problems = check(ply)
        status = "ok" if not problems else "FAIL: " + "; ".join(problems)
        print(f"{ply.name}: {status}")
        failed += bool(problems)
    print(f"{len(plys) - failed}/{len(plys)} files match (trimesh {trimesh.__version__})")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
