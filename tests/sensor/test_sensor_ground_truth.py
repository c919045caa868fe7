"""Ground-truth object clouds: on the surface, 2 mm voxels, outward normals, cached."""

import numpy as np
import trimesh
from sim.helpers import box_object, prism_object

from gpp.sensor import ground_truth as G


def test_cloud_on_surface_with_outward_normals(tmp_path):
    obj = prism_object("p", 0.03, 0.10, sections=16)
    config = G.GroundTruthConfig(cache_dir=str(tmp_path))
    points, normals = G.ground_truth_cloud(obj, config)
    assert points.shape == normals.shape and points.dtype == np.float32
    closest, distance, triangle = trimesh.proximity.closest_point(obj.mesh, points)
    assert distance.max() < 1e-5
    outward = np.sum(normals * obj.mesh.face_normals[triangle], axis=1)
    assert np.mean(outward > 0.0) > 0.995  # oriented outward
    assert np.mean(outward > 0.9) > 0.9  # PCA over 30 neighbours (~1 cm) blurs the 22.5 deg edges
    # one point per 2 mm voxel, and the whole surface covered (area / voxel face ~ point count)
    cells = np.floor(points / 0.002).astype(np.int64)
    # (float32 rounding moves points on faces lying exactly on voxel boundaries into the neighbour cell)
    assert len(np.unique(cells, axis=0)) > 0.97 * len(points)
    assert len(points) > 0.5 * obj.mesh.area / 0.002**2
    top = points[points[:, 2] > 0.0999]
    bottom = points[points[:, 2] < 1e-4]
    assert len(top) > 50 and len(bottom) > 50  # seen from above and below


def test_cache_in_memory_and_on_disk(tmp_path):
    obj = box_object("b", (0.05, 0.04, 0.03))
    config = G.GroundTruthConfig(cache_dir=str(tmp_path))
    first = G.ground_truth_cloud(obj, config)
    files = list(tmp_path.glob("gt_*.npz"))
    assert len(files) == 1
    with np.load(files[0], allow_pickle=False) as data:
        assert np.array_equal(data["points"], first[0])
    G._MEMORY.clear()
    again = G.ground_truth_cloud(obj, config)  # from disk
    assert np.array_equal(again[0], first[0]) and np.array_equal(again[1], first[1])
    assert G.ground_truth_cloud(obj, config) is G.ground_truth_cloud(obj, config)
