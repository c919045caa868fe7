"""The shipped SP weight sets in the `sp` cost: a clearly antipodal grasp on a box outranks a clearly
non-antipodal one, with the reference-width networks and with the narrow ones."""

import numpy as np
import pytest

from gpp.perception.success import SP_WEIGHT_SETS, default_sp_weights


def _shipped(weights: str) -> bool:
    return all(
        (default_sp_weights(k, weights=weights) / "params.msgpack").is_file() for k in ("grasp", "place")
    )


def _box_cloud(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    import trimesh

    box = trimesh.creation.box(extents=(0.05, 0.07, 0.08))
    box.apply_translation([0.40, 0.0, -0.08 + 0.04])
    points, faces = trimesh.sample.sample_surface_even(box, 1024, seed=int(rng.integers(2**31)))
    points = np.asarray(points)
    while len(points) < 1024:  # sample_surface_even may return fewer
        points = np.concatenate([points, points[: 1024 - len(points)]])
        faces = np.concatenate([faces, faces[: 1024 - len(faces)]])
    return points[:1024], np.asarray(box.face_normals)[faces[:1024]]


def _top_down_grasp(closing_direction: np.ndarray, centre: np.ndarray) -> np.ndarray:
    y = closing_direction / np.linalg.norm(closing_direction)
    z = np.array([0.0, 0.0, 1.0])  # palm up: the hand approaches from above
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = np.cross(y, z), y, z, centre
    return pose


@pytest.mark.parametrize("weights", SP_WEIGHT_SETS)
def test_sp_cost_ranks_antipodal_grasp_above_non_antipodal(weights):
    assert _shipped(weights), (
        f"the {weights!r} SP weight set is missing under assets/weights/sp_grasp, sp_place"
    )
    from gpp.costs.inputs import make_object_cloud
    from gpp.costs.scoring import score_grasps_and_places
    from gpp.geometry.placements import sample_temporary_places
    from gpp.perception.success import sp_models

    points, normals = _box_cloud(np.random.default_rng(0))
    cloud, uncertainties = make_object_cloud(points, normals)
    centre = np.array([0.40, 0.0, -0.01])  # 3 cm below the top face: fingers cover the upper part
    antipodal = _top_down_grasp(np.array([1.0, 0.0, 0.0]), centre)  # across the 5 cm faces
    diagonal = _top_down_grasp(np.array([0.05, 0.07, 0.0]), centre)  # corner to corner: 36 deg off
    places = sample_temporary_places(points, 2, 0).placed_from_cloud
    scores = score_grasps_and_places(
        "sp", cloud, uncertainties, np.stack([antipodal, diagonal]), places, sp=sp_models(weights=weights)
    )
    probs = np.asarray(scores.grasp_probs)
    assert probs[0] > probs[1], probs
    assert np.all((np.asarray(scores.place_probs) >= 0) & (np.asarray(scores.place_probs) <= 1))
