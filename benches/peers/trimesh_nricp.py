#!/usr/bin/env python3
"""trimesh peer of our LARAP registration.

Runs trimesh.registration.nricp_amberg (Amberg et al. 2007, optimal-step
non-rigid ICP) on the pair written by

    cargo run --release --example export_larap_pair -- DIR

— the template at our rigid start (DIR/start.ply, template topology) against
the 200k-point noisy target cloud (DIR/target.ply) — and prints its time, mean
and p95 per-vertex error (against DIR/truth.ply, same topology) and the mean
distance of the 20k clean surface samples (DIR/clean.ply) to the registered
surface, beside ours (DIR/ours.json).

    python3 benches/peers/trimesh_nricp.py DIR [--steps default|short]

Pinned (tested with): trimesh==5.2.4 scipy==1.17.1 numpy==2.4.6 rtree==1.4.1
(pip install trimesh==5.2.4 scipy==1.17.1 numpy==2.4.6 rtree==1.4.1).
Not run in CI.
"""
import json
import sys
import time

import numpy as np
import trimesh
from trimesh.registration import nricp_amberg


def per_vertex(got, truth):
    d = np.linalg.norm(got - truth, axis=1) * 1000.0
    d.sort()
    rank = max(int(np.ceil(0.95 * len(d))), 1) - 1  # nearest rank, as eval::DistanceStats
    return d.mean(), d[rank]


def surface(points, vertices, faces):
    mesh = trimesh.Trimesh(vertices=vertices, faces=faces, process=False)
    _, dist, _ = trimesh.proximity.closest_point(mesh, points)
    return dist.mean() * 1000.0


def main():
    out = sys.argv[1]
    short = "--steps" in sys.argv and sys.argv[sys.argv.index("--steps") + 1] == "short"
    start = trimesh.load(f"{out}/start.ply", process=False)
    truth = trimesh.load(f"{out}/truth.ply", process=False)
    target = trimesh.load(f"{out}/target.ply", process=False)
    clean = trimesh.load(f"{out}/clean.ply", process=False)
    points = np.asarray(target.vertices, dtype=np.float64)
    steps = None  # trimesh's default schedule: 4 steps of at most 10 iterations
    if short:
        steps = [[0.01, 10, 0.5, 3], [0.02, 5, 0.5, 3], [0.03, 2.5, 0.5, 3], [0.01, 0, 0.0, 3]]
    t = time.perf_counter()
    # Target as a point cloud (a face-less Trimesh: 5.2.4's PointCloud path
    # asks for `.faces`): nearest points by cKDTree, normals estimated from 8
    # neighbours (trimesh's default for clouds).
    cloud = trimesh.Trimesh(vertices=points, faces=np.zeros((0, 3), dtype=np.int64), process=False)
    result = nricp_amberg(start, cloud, steps=steps, use_faces=False)
    elapsed = time.perf_counter() - t
    truth_v = np.asarray(truth.vertices, dtype=np.float64)
    clean_p = np.asarray(clean.vertices, dtype=np.float64)
    faces = np.asarray(start.faces)
    rows = []
    s_mean, s_p95 = per_vertex(np.asarray(start.vertices), truth_v)
    rows.append(("rigid start (input)", float("nan"), s_mean, s_p95,
                 surface(clean_p, np.asarray(start.vertices), faces)))
    mean, p95 = per_vertex(result, truth_v)
    rows.append((f"trimesh nricp_amberg ({'short' if short else 'default'} steps)",
                 elapsed * 1000.0, mean, p95, surface(clean_p, result, faces)))
    ours = json.load(open(f"{out}/ours.json"))
    for r in ours["results"]:
        rows.append((f"scanbooth {r['method']}", r["time_ms"], r["mean_mm"], r["p95_mm"],
                     r["surface_mm"]))
    print(f"template {len(truth_v)} vertices, target {len(points)} points, "
          f"person {ours['person']}{' (posed)' if ours['posed'] else ''}")
    print(f"| method | time | mean | p95 | surface |")
    print(f"|---|---|---|---|---|")
    for name, ms, mean, p95, surf in rows:
        time_s = "" if np.isnan(ms) else f"{ms / 1000.0:.2f} s"
        print(f"| {name} | {time_s} | {mean:.1f} mm | {p95:.1f} mm | {surf:.2f} mm |")


if __name__ == "__main__":
    main()
