#!/usr/bin/env python3
"""Reference values for tests/backproject.rs, computed by Open3D itself.

Back-projects the real depth frames of ../shared/realdata with Open3D's
`PointCloud.create_from_depth_image` (PrimeSense default intrinsics:
fx = fy = 525, cx = 319.5, cy = 239.5) and prints the valid-point count and
the centroid (camera frame, metres) with 17 significant digits, to be
hard-coded in the Rust test.

    pip install open3d numpy   # plus `apt-get install -y libusb-1.0-0`
    python3 tests/python/open3d_backproject_reference.py [REALDATA_DIR]

REALDATA_DIR defaults to ../shared/realdata relative to the repository root.
"""
import os
import sys

import numpy as np
import open3d as o3d

root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
realdata = sys.argv[1] if len(sys.argv) > 1 else os.path.join(root, "..", "shared", "realdata")

intrinsic = o3d.camera.PinholeCameraIntrinsic(
    o3d.camera.PinholeCameraIntrinsicParameters.PrimeSenseDefault
)
print("open3d", o3d.__version__)
print("intrinsic", intrinsic.intrinsic_matrix.tolist())

# (file, depth_scale, depth_trunc): Open3D's default trunc is 3 m; TUM is
# compared with the truncation set beyond every valid depth (10 m < 65535/5000).
cases = [
    ("person-depth.png", 1000.0, 3.0),
    ("tum-depth.png", 5000.0, 1000.0),
]
for name, scale, trunc in cases:
    depth = o3d.io.read_image(os.path.join(realdata, name))
    pcd = o3d.geometry.PointCloud.create_from_depth_image(
        depth, intrinsic, depth_scale=scale, depth_trunc=trunc
    )
    pts = np.asarray(pcd.points)
    c = pts.mean(axis=0)
    raw = np.asarray(depth)
    print(
        f"{name}: scale {scale} trunc {trunc}: count {len(pts)} "
        f"(nonzero pixels {int((raw > 0).sum())}, max raw {int(raw.max())}) "
        f"centroid [{c[0]:.17g}, {c[1]:.17g}, {c[2]:.17g}]"
    )
