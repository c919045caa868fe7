"""Episodes: config and seeds, release poses, one tiny canonical episode end to end, resumption, the CLI.

Every run uses ground-truth perception, the step cost, tiny sample counts and no motion planning, so that
compile time dominates; the other tasks' end-to-end episodes are in test_episodes_tasks.py (slow).
"""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from gpp import frames
from gpp.errors import GppError
from gpp.evaluation import episodes as ep
from gpp.evaluation.results import ResultsLog

TINY = dict(iterations=2, grasps_per_iteration=50, temporary_places_per_iteration=1, motion_planning=False)
TINIER = dict(iterations=1, grasps_per_iteration=30, temporary_places_per_iteration=0, motion_planning=False)
# Fields that must be equal between two runs of the same seeded episode (times and attempt ids differ).
DETERMINISTIC_STEP = (
    "plan_found",
    "plan_length",
    "place_executed",
    "grasp_success",
    "grasp_antipodal",
    "temp_place_stable_geometric",
    "temp_place_stable_physics",
    "cost",
    "planned_object_gt",
    "grasped_objects",
    "n_goals",
    "n_objects_perceived",
)
DETERMINISTIC_EPISODE = (
    "n_placed",
    "task_success",
    "episode_seed",
    "objects",
    "position_error_m",
    "n_cycles",
)


def _strip(records, fields):
    return [(r["episode"], r.get("step"), [r.get(f) for f in fields]) for r in records]


# ------------------------------------------------------------------------------------------------ units


def test_perception_modes_accept_hyphens_and_reject_unknown_names():
    assert ep.perception_mode("gt-seg") == "gt_seg"
    assert ep.perception_mode("GT_SEG_NO_COMP") == "gt_seg_no_comp"
    with pytest.raises(GppError, match="gt-seg-no-comp"):
        ep.perception_mode("oracle")


def test_config_validates_names_and_canonicalises_them():
    config = ep.EpisodeConfig(task="packing", cost="MC+GQ", perception="gt-seg")
    assert (config.cost, config.perception) == ("mc+gq", "gt_seg")
    with pytest.raises(GppError, match="valid tasks"):
        ep.EpisodeConfig(task="stacking")
    with pytest.raises(GppError, match="valid costs"):
        ep.EpisodeConfig(cost="fancy")
    with pytest.raises(GppError, match="execution"):
        ep.EpisodeConfig(execution="all")


def test_planner_config_takes_task_reference_values_unless_overridden():
    assert ep.EpisodeConfig(task="bottles").planner_config().grasps_per_iteration == 100
    assert ep.EpisodeConfig(task="packing").planner_config().temporary_places_per_iteration == 3
    small = ep.EpisodeConfig(task="packing", temporary_places_per_iteration=0, iterations=2)
    planner = small.planner_config()
    assert (planner.temporary_places_per_iteration, planner.iterations) == (0, 2)
    assert ep.EpisodeConfig(task="packing").cycles() == 6


def test_results_config_names_the_configuration_and_seed():
    config = ep.EpisodeConfig(objects_dir="/data/meshes")
    key = config.results_config(3)
    assert key["split"] == "objects:/data/meshes" and key["seed"] == 3 and "objects_dir" not in key
    json.dumps(key)  # JSON-ready
    # a field added later is keyed only when set, so earlier results files keep their keys
    assert "obstacle_min_certainty" not in key
    set_key = ep.EpisodeConfig(obstacle_min_certainty=0.5).results_config(3)
    assert set_key["obstacle_min_certainty"] == 0.5
    assert ep.EpisodeConfig(obstacle_min_certainty=0.5).planner_config().obstacle_min_certainty == 0.5
    with pytest.raises(GppError, match="obstacle_min_certainty"):
        ep.EpisodeConfig(obstacle_min_certainty=1.5)
    # the sp networks' dtype: keyed for the sp cost only, by what it resolves to, and not when float32
    assert "sp_dtype" not in key and "sp_dtype" not in ep.EpisodeConfig(sp_dtype="bfloat16").results_config(3)
    sp_key = ep.EpisodeConfig(cost="sp", sp_dtype="bfloat16").results_config(3)
    assert sp_key["sp_dtype"] == "bfloat16"
    assert "sp_dtype" not in ep.EpisodeConfig(cost="sp", sp_dtype="float32").results_config(3)
    from gpp.perception.success import resolve_compute_dtype

    auto_key = ep.EpisodeConfig(cost="sp").results_config(3)
    assert auto_key.get("sp_dtype", "float32") == resolve_compute_dtype("auto")
    with pytest.raises(GppError, match="auto, bfloat16, float32"):
        ep.EpisodeConfig(sp_dtype="float16")
    assert "sp_weights" not in key
    assert ep.EpisodeConfig(sp_weights="narrow").results_config(3)["sp_weights"] == "narrow"
    with pytest.raises(GppError, match="default, narrow"):
        ep.EpisodeConfig(sp_weights="wide")


def test_results_key_names_the_perception_networks_by_their_parameters(tmp_path):
    from gpp.perception.checkpoint import perception_weights, save_checkpoint, weights_digest
    from gpp.perception.recipes import get_recipe
    from gpp.perception.segmentation import init_segmenter

    tiny = get_recipe("tiny").segmentation  # 256 points

    assert "perception_weights" not in ep.EpisodeConfig(perception="gt").results_config(0)
    assert "perception_weights" not in ep.EpisodeConfig(perception="gt-seg-no-comp").results_config(0)
    gt_seg = ep.EpisodeConfig(perception="gt-seg").results_config(0)["perception_weights"]
    assert gt_seg == {"completion": weights_digest(perception_weights("completion"))}
    full = ep.EpisodeConfig(perception="full").results_config(0)
    assert set(full["perception_weights"]) == {"completion", "segmentation"}
    assert "segmenter_weights" not in full and "completer_weights" not in full
    # another shipped set, or a folder of one's own, is another configuration (never resumes these episodes)
    dgcnn = ep.EpisodeConfig(perception="full", segmenter_weights="dgcnn").results_config(0)
    assert dgcnn["perception_weights"]["segmentation"] != full["perception_weights"]["segmentation"]
    assert dgcnn["perception_weights"]["completion"] == full["perception_weights"]["completion"]
    mine = tmp_path / "seg"
    save_checkpoint(mine, init_segmenter(tiny))
    config = ep.EpisodeConfig(perception="full", segmenter_weights=str(mine))
    first = config.results_config(0)["perception_weights"]["segmentation"]
    assert first == weights_digest(mine) != full["perception_weights"]["segmentation"]
    assert ep.load_perception(config)[1].config.num_points == 256
    save_checkpoint(mine, init_segmenter(tiny, seed=1))  # retrained in place: a new key
    assert config.results_config(0)["perception_weights"]["segmentation"] != first
    with pytest.raises(GppError, match="default, dgcnn"):
        ep.EpisodeConfig(perception="full", segmenter_weights="wide").results_config(0)
    with pytest.raises(GppError, match="neither a shipped set"):
        ep.load_perception(ep.EpisodeConfig(perception="gt-seg", completer_weights=str(tmp_path / "none")))


def test_results_key_names_the_sp_networks_by_their_digests(tmp_path, monkeypatch):
    import gpp.perception.success as success
    from gpp.perception.checkpoint import weights_digest

    assert "sp_networks" not in ep.EpisodeConfig(cost="gq").results_config(0)
    networks = {
        weights: ep.EpisodeConfig(cost="sp", sp_weights=weights).results_config(0)["sp_networks"]
        for weights in success.SP_WEIGHT_SETS
    }
    for kind in ("grasp", "place"):
        for weights, digests in networks.items():
            assert digests[kind] == weights_digest(success.default_sp_weights(kind, weights=weights))
        # each set (the narrow ones: same widths, other training data) is its own configuration
        assert len({digests[kind] for digests in networks.values()}) == len(networks)
    default = ep.EpisodeConfig(cost="sp").results_config(0)["sp_networks"]
    assert default == networks["default"]
    # a shipped set whose temperature is refitted under the same name is another configuration
    for kind in ("grasp", "place"):
        shutil.copytree(success.default_sp_weights(kind), tmp_path / f"sp_{kind}" / "default")
    config_file = tmp_path / "sp_grasp" / "default" / "config.json"
    saved = json.loads(config_file.read_text())
    saved["config"]["temperature"] *= 1.5
    config_file.write_text(json.dumps(saved))
    monkeypatch.setattr(success, "WEIGHTS_DIR", tmp_path)
    refitted = ep.EpisodeConfig(cost="sp").results_config(0)["sp_networks"]
    assert refitted["place"] == default["place"] and refitted["grasp"] != default["grasp"]


def test_sp_weights_may_be_a_folder_of_ones_own(tmp_path):
    """train/sp_train.py's OUT/weights with only a grasp network: that one, the shipped place network; the
    results key names both by digest and not by the folder's path, so a copy elsewhere resumes the same."""
    import gpp.perception.success as success
    from gpp.perception.checkpoint import weights_digest

    config = success.SuccessConfig.for_kind(
        "grasp", label="antipodal", encoder_widths1=(8, 16), encoder_widths2=(16, 32), head_widths=(32,)
    )
    mine = tmp_path / "weights" / "sp_grasp" / "default"
    success.save_success(mine, success.init_success(config, seed=4))
    episodes = ep.EpisodeConfig(cost="sp", sp_weights=str(tmp_path / "weights"))
    paths = episodes.sp_weight_paths()
    assert paths == {"grasp": mine, "place": success.default_sp_weights("place")}
    key = episodes.results_config(0)
    assert "sp_weights" not in key
    assert key["sp_networks"]["grasp"] == weights_digest(mine)
    shipped = ep.EpisodeConfig(cost="sp").results_config(0)["sp_networks"]
    assert key["sp_networks"]["place"] == shipped["place"]
    shutil.copytree(tmp_path / "weights", tmp_path / "copy")
    assert ep.EpisodeConfig(cost="sp", sp_weights=str(tmp_path / "copy")).results_config(0) == key
    models = success.sp_models(weights=str(tmp_path / "weights"))
    assert models.grasp_params.config == config
    (tmp_path / "empty").mkdir()
    for name in (str(tmp_path / "empty"), str(tmp_path / "nowhere")):
        valid = "valid SP weight sets: default, narrow, narrow_hm, narrow_free, or a folder"
        with pytest.raises(GppError, match=valid):
            ep.EpisodeConfig(cost="sp", sp_weights=name)


def test_merge_observed_is_keyed_and_applied_with_the_recorded_calibration():
    from gpp.perception.checkpoint import perception_weights, read_config

    assert "merge_observed" not in ep.EpisodeConfig(perception="full").results_config(0)
    merged = ep.EpisodeConfig(perception="gt-seg", merge_observed=True)
    assert merged.results_config(0)["merge_observed"] is True
    completer, _ = ep.load_perception(merged)
    fitted = read_config(perception_weights("completion"))[2]["observed_merge"]
    assert completer.config.merge_observed
    assert completer.config.observed_certainty == fitted["observed_certainty"]
    assert completer.config.calibration_scale == fitted["calibration_scale"]
    plain, _ = ep.load_perception(ep.EpisodeConfig(perception="gt-seg"))
    assert not plain.config.merge_observed
    assert plain.config.calibration_scale != fitted["calibration_scale"]


def test_episode_seeds_depend_on_seed_and_index_only():
    seeds = [ep.episode_seed(0, i) for i in range(50)]
    assert len(set(seeds)) == 50
    assert ep.episode_seed(0, 7) == seeds[7]
    assert ep.episode_seed(1, 7) != seeds[7]


def test_missing_weights_name_the_missing_file(tmp_path, monkeypatch):
    import gpp.perception.success as success

    monkeypatch.setattr(success, "WEIGHTS_DIR", tmp_path)  # an install without the SP weights
    with pytest.raises(GppError, match=r"sp_grasp.*config\.json is missing"):
        ep.load_sp(ep.EpisodeConfig(cost="sp"))
    monkeypatch.undo()
    assert ep.load_sp(ep.EpisodeConfig(cost="sp")) is not None  # the shipped weights
    assert ep.load_sp(ep.EpisodeConfig(cost="mc")) is None
    assert ep.load_perception(ep.EpisodeConfig(perception="gt")) == (None, None)


def test_canonical_goal_needs_no_packing_box_in_the_collision_model():
    assert ep.task_collision_config("packing").packing_box
    assert not ep.task_collision_config("canonical").packing_box


def test_release_pose_is_lifted_out_of_the_table_and_kept_when_clear():
    from gpp.objects.generators import generate
    from gpp.sim.world import WorldConfig, build_world

    obj = generate("box", 1001)
    world = build_world([obj], (), WorldConfig())
    qpos = world.qpos_from_poses(np.eye(4)[None])
    sunk = np.eye(4)
    sunk[:3, 3] = [0.4, 0.0, frames.TABLE_Z - 0.02]  # the bottom 2 cm inside the table
    lifted = ep._lift_clear(world, qpos, 0, sunk)
    assert frames.TABLE_Z - 0.0015 <= lifted[2, 3] <= frames.TABLE_Z + 0.004
    assert np.allclose(lifted[:2, 3], sunk[:2, 3]) and np.allclose(lifted[:3, :3], np.eye(3))
    clear = sunk.copy()
    clear[2, 3] = frames.TABLE_Z + 0.01
    assert abs(ep._lift_clear(world, qpos, 0, clear)[2, 3] - (clear[2, 3] + 0.0005)) < 1e-9


def test_only_rejects_indices_outside_the_run(tmp_path):
    with pytest.raises(GppError, match="must lie in"):
        ep.run_episodes(episodes=2, results_path=tmp_path / "r.jsonl", only=[2])


# ----------------------------------------------------------------------------------------- end to end


def test_one_canonical_episode_end_to_end(tmp_path):
    """Seed 0, episode 2 with TINY sizes: a direct plan is found, executed and judged at the goal."""
    path = tmp_path / "results.jsonl"
    records = ep.run_episodes(
        "canonical", "test1", "step", "gt", episodes=3, seed=0, results_path=path, only=[2], **TINY
    )
    assert [r["episode"] for r in records] == [2]
    log = ResultsLog(path)
    (step,) = log.steps()
    (episode,) = log.episodes()
    assert step["plan_found"], step["reason"]
    assert step["plan_length"] in (2, 4, 6) and step["cost"] == step["plan_length"]  # step cost: w1 m
    assert 1 <= len(step["grasp_success"]) <= step["plan_length"] // 2
    assert len(step["grasp_antipodal"]) == len(step["grasp_success"])
    assert len(step["temp_place_stable_geometric"]) == len(step["temp_place_stable_physics"])
    # The oracle's goal, the rigid carry and the judge agree: an executed plan puts the object at the goal.
    assert step["place_executed"] == all(step["grasp_success"])
    assert episode["n_placed"] == int(step["place_executed"])
    assert episode["task_success"] == step["place_executed"]
    if step["place_executed"]:
        assert episode["position_error_m"] < 0.02 and episode["angle_error_deg"] < 15.0
        assert episode["object_index"] == step["grasped_objects"][-1]
    assert episode["n_cycles"] == 1  # canonical: one attempt per episode


def test_killed_run_resumes_to_the_uninterrupted_results(tmp_path):
    whole = tmp_path / "whole.jsonl"
    ep.run_episodes(episodes=2, seed=5, results_path=whole, **TINIER)

    killed = tmp_path / "killed.jsonl"

    def kill(record):
        raise KeyboardInterrupt("killed after one episode")

    with pytest.raises(KeyboardInterrupt):
        ep.run_episodes(episodes=2, seed=5, results_path=killed, on_episode=kill, **TINIER)
    assert len(ResultsLog(killed).episodes()) == 1
    seen = []
    ep.run_episodes(episodes=2, seed=5, results_path=killed, on_episode=seen.append, **TINIER)
    assert [r["episode"] for r in seen] == [1]  # the finished episode is skipped
    a, b = ResultsLog(whole), ResultsLog(killed)
    assert _strip(a.episodes(), DETERMINISTIC_EPISODE) == _strip(b.episodes(), DETERMINISTIC_EPISODE)
    assert _strip(a.steps(), DETERMINISTIC_STEP) == _strip(b.steps(), DETERMINISTIC_STEP)


def test_cli_runs_a_tiny_configuration_and_writes_the_report(tmp_path, capsys):
    from gpp import cli

    out = tmp_path / "run"
    argv = ["eval", "--out", str(out), "--episodes", "1", "--cost", "step", "--iterations", "1"]
    argv += ["--grasps", "30", "--places", "0", "--no-motion", "--batch", "1", "--seed", "5"]
    assert cli.main(argv) == 0
    text = capsys.readouterr().out
    assert "Place execution success" in text or "Regrasp plan found" in text
    for name in ("summary.md", "summary.csv", "summary.png"):
        assert (out / name).is_file()
    found = [s for s in ResultsLog(next((out / "results").glob("*.jsonl"))).steps() if s["plan_found"]]
    assert found  # seed 5 finds a plan, and the report says how it ended
    assert "Why the plans found did not execute" in (out / "summary.md").read_text()
    (results,) = (out / "results").glob("*.jsonl")
    assert results.name == "canonical_test1_step_gt.jsonl"
    assert len(ResultsLog(results).episodes()) == 1
    assert cli.main(["eval", "--out", str(out), "--perception", "telepathy"]) != 0
    assert "gt-seg-no-comp" in capsys.readouterr().err


def test_pad_goals_repeats_each_objects_goals_to_the_bucket():
    from gpp.tasks import Goal

    goals = [Goal(np.eye(4), float(k), k % 2) for k in range(5)]  # object 0: 3 goals, object 1: 2
    padded = ep.pad_goals(goals, 4)
    assert padded[:5] == goals
    counts = [sum(g.object_index == i for g in padded) for i in (0, 1)]
    assert counts == [4, 4]
    assert {g.cost for g in padded if g.object_index == 0} == {0.0, 2.0, 4.0}
    assert ep.pad_goals(goals, 1) == goals


def test_shards_merge_to_the_unsharded_results(tmp_path, capsys):
    """Two `--shard I/2` runs, then a plain run that merges them: the same episodes as one plain run."""
    from gpp import cli
    from gpp.commands.eval import parse_shard

    base = ["eval", "--episodes", "2", "--cost", "step", "--iterations", "1", "--grasps", "30"]
    base += ["--places", "0", "--no-motion", "--batch", "1", "--seed", "5"]
    whole, sharded = tmp_path / "whole", tmp_path / "sharded"
    assert cli.main([*base, "--out", str(whole)]) == 0
    for index in (0, 1):
        assert cli.main([*base, "--out", str(sharded), "--shard", f"{index}/2"]) == 0
    results = sharded / "results"
    shards = sorted(p.name for p in results.glob("*.shard-*.jsonl"))
    assert shards == [f"canonical_test1_step_gt.shard-{i}-of-2.jsonl" for i in (0, 1)]
    assert [r["episode"] for r in ResultsLog(results / shards[1]).episodes()] == [1]
    capsys.readouterr()
    assert cli.main([*base, "--out", str(sharded)]) == 0
    assert "merged 1 episodes" in capsys.readouterr().out
    a = ResultsLog(whole / "results" / "canonical_test1_step_gt.jsonl")
    b = ResultsLog(results / "canonical_test1_step_gt.jsonl")
    assert len(b.episodes()) == 2
    key = lambda r: r["episode"]  # noqa: E731
    assert _strip(sorted(a.episodes(), key=key), DETERMINISTIC_EPISODE) == _strip(
        sorted(b.episodes(), key=key), DETERMINISTIC_EPISODE
    )
    assert ResultsLog(results / "canonical_test1_step_gt.jsonl").merge(results / shards[0]) == 0
    # re-split with another shard count: the episodes of the merged file are skipped
    again = [a if a != "2" else "3" for a in base]
    assert cli.main([*again, "--out", str(sharded), "--shard", "0/1"]) == 0
    resplit = ResultsLog(results / "canonical_test1_step_gt.shard-0-of-1.jsonl")
    assert [r["episode"] for r in resplit.episodes()] == [2]
    # ... and so are those of shard files of another count that were never merged
    other = tmp_path / "other" / "results"
    other.mkdir(parents=True)
    for name in shards + ["canonical_test1_step_gt.shard-0-of-1.jsonl"]:
        shutil.copy(results / name, other / name)
    four = [*base[:1], "--episodes", "4", *base[3:], "--out", str(other.parent)]
    assert cli.main([*four, "--shard", "0/2"]) == 0  # episode 2 is in the 0-of-1 file: nothing runs
    assert [r["episode"] for r in ResultsLog(other / shards[0]).episodes()] == [0]
    assert parse_shard("3/4") == (3, 4) and parse_shard(None) is None
    for bad in ("4/4", "1", "a/b", "0/0"):
        with pytest.raises(GppError, match="--shard"):
            parse_shard(bad)
