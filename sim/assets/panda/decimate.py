"""Shrink the Panda's visual meshes by vertex clustering (how sim/assets/panda/*.stl were made).

The upstream visual STLs (gymnasium-robotics, kitchen_franka/franka_assets/meshes/visual) are
6.5 MB; at the camera's 640x480 a 3 mm cluster grid is indistinguishable and the repository
stays small. Run: ``python sim/assets/panda/decimate.py SRC_DIR DST_DIR [cell_m]``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np


def read_stl(path: Path) -> np.ndarray:
    """Triangles (N, 3, 3) of a binary STL, m."""
    raw = path.read_bytes()
    n = int(np.frombuffer(raw, "<u4", 1, 80)[0])
    rec = np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
    return np.frombuffer(raw, rec, n, 84)["v"].astype(np.float64)


def write_stl(path: Path, tris: np.ndarray) -> None:
    rec = np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
    out = np.zeros(len(tris), rec)
    normal = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
    out["n"], out["v"] = normal, tris
    path.write_bytes(b"decimated panda visual mesh".ljust(80, b" ") + np.uint32(len(tris)).tobytes() + out.tobytes())


def decimate(tris: np.ndarray, cell_m: float) -> np.ndarray:
    verts = tris.reshape(-1, 3)
    keys = np.floor(verts / cell_m).astype(np.int64)
    _, cluster, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    cluster = cluster.reshape(-1)
    centre = np.zeros((counts.size, 3))
    np.add.at(centre, cluster, verts)
    centre /= counts[:, None]
    faces = cluster.reshape(-1, 3)
    ok = (faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])
    faces = faces[ok]
    _, first = np.unique(np.sort(faces, axis=1), axis=0, return_index=True)
    return centre[faces[np.sort(first)]]


if __name__ == "__main__":
    src, dst = Path(sys.argv[1]), Path(sys.argv[2])
    cell = float(sys.argv[3]) if len(sys.argv) > 3 else 0.003
    dst.mkdir(parents=True, exist_ok=True)
    for f in sorted(src.glob("*.stl")):
        tris = read_stl(f)
        small = decimate(tris, cell)
        write_stl(dst / f.name, small)
        print(f"{f.name}: {len(tris)} -> {len(small)} triangles")
