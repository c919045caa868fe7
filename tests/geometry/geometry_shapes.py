"""Small seeded clouds and poses shared by the geometry tests (a uniquely named helper module, importable
from any test folder's sys.path entry without clashing with other folders' conftest modules)."""

import numpy as np
import trimesh


def box_cloud(extents=(0.06, 0.04, 0.10), n=400, seed=0):
    """Surface sample of a box centred at the origin with exact outward face normals."""
    mesh = trimesh.creation.box(extents)
    points, faces = trimesh.sample.sample_surface(mesh, n, seed=seed)
    return points.astype(np.float32), mesh.face_normals[faces].astype(np.float32)


def pose_from_axes(x, y, centre):
    """Hand pose with the given x and y axes (z = x cross y) at `centre`."""
    x = np.asarray(x, float) / np.linalg.norm(x)
    y = np.asarray(y, float) / np.linalg.norm(y)
    out = np.eye(4)
    out[:3, 0], out[:3, 1], out[:3, 2], out[:3, 3] = x, y, np.cross(x, y), centre
    return out
