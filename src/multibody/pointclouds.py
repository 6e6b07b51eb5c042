"""Reading a user's point clouds: ``.npy`` arrays and the point-cloud files open3d reads."""

from __future__ import annotations

from pathlib import Path

import numpy as np

#: files read by open3d's ``read_point_cloud``
OPEN3D_SUFFIXES = (".ply", ".pcd", ".xyz", ".xyzn", ".xyzrgb", ".pts")
SUFFIXES = (".npy", *OPEN3D_SUFFIXES)


def read_points(path: str | Path) -> np.ndarray:
    """The points (N, 3) float32 of a ``.npy`` array or an open3d point-cloud file.

    A ``.npy`` file must hold an (N, 3) numeric array. Errors name the file and the problem:
    a missing file, an unknown suffix, a file without points, a PLY that holds a mesh (its
    vertices are no sample of its surface), a wrong shape, NaN or inf coordinates.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such point-cloud file")
    suffix = path.suffix.lower()
    if suffix == ".npy":
        try:
            points = np.load(path, allow_pickle=False)
        except (ValueError, OSError) as err:
            raise ValueError(f"{path}: not a readable .npy array ({err})") from err
        if points.ndim != 2 or points.shape[1] != 3 or not np.issubdtype(points.dtype, np.number):
            raise ValueError(f"{path}: a .npy point cloud must be a numeric (N, 3) array, got "
                             f"{points.dtype} {points.shape}")
    elif suffix in OPEN3D_SUFFIXES:
        try:
            import open3d as o3d
        except ImportError as err:  # open3d needs the system library libusb-1.0-0 to import
            raise ImportError(f"reading {suffix} files needs open3d (open3d-cpu): {err}") from err
        points = np.asarray(o3d.io.read_point_cloud(str(path)).points)
        if suffix == ".ply" and len(points):
            # quiet: open3d warns that a point-cloud PLY "appears to be a PointCloud"
            with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
                triangles = len(o3d.io.read_triangle_mesh(str(path)).triangles)
            if triangles:
                raise ValueError(f"{path}: holds a mesh ({triangles} triangles), not a point "
                                 "cloud; sample its surface into points first")
    else:
        raise ValueError(f"{path}: unknown point-cloud suffix {path.suffix!r}; "
                         f"supported: {', '.join(SUFFIXES)}")
    if len(points) == 0:
        raise ValueError(f"{path}: holds no points")
    bad = ~np.isfinite(points).all(axis=1)
    if bad.any():
        raise ValueError(f"{path}: {int(bad.sum())} point(s) with NaN or inf coordinates "
                         f"(first at row {int(np.argmax(bad))})")
    return points.astype(np.float32)
