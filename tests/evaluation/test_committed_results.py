"""The result files committed under docs/results (the columns the README's tables quote) stay readable by
the current results reader, and each holds the episodes the docs say it holds."""

from pathlib import Path

from gpp.evaluation.results import complete_records, config_key, read_records
from gpp.perception.checkpoint import perception_weights, weights_digest
from gpp.perception.success import default_sp_weights

RESULTS = Path(__file__).resolve().parents[2] / "docs" / "results"
# the completer that perceived every committed column: the fifth session's, shipped as the default until the
# twenty-fourth session (assets/weights/completion/default in the git history up to commit e98bed9); the
# shipped completer has continued from it (its checkpoint's metadata: resumed_from)
COMMITTED_COMPLETER = "cebec46bef63"

# episodes each file holds, as docs/episodes.md states (session that completed it)
EPISODES = {
    "packing_test1_gq_full.jsonl": 100,  # eleventh
    "packing_test1_cu_full.jsonl": 100,  # twelfth
    "packing_test1_sp_full_narrow.jsonl": 100,  # twenty-fourth (rerun with the current SP grasp input)
    "packing_test1_none_full.jsonl": 100,  # thirteenth
    "packing_test1_step_full.jsonl": 100,  # thirteenth (CPU rerun)
    "packing_test1_mc-gq_full.jsonl": 100,  # fourteenth (CPU rerun)
    "packing_test1_mc_full.jsonl": 100,  # fourteenth (CPU rerun)
}


def test_committed_result_files_load_with_complete_episodes():
    files = sorted(RESULTS.glob("*.jsonl"))
    assert files, f"no result files under {RESULTS}"
    weights = {
        "completion": COMMITTED_COMPLETER,
        "segmentation": weights_digest(perception_weights("segmentation", "dgcnn")),
    }
    counts = {}
    for path in files:
        episodes, steps = complete_records(read_records(path)[0])
        assert episodes and steps, path.name
        keys = {config_key(e["config"]) for e in episodes}
        assert len(keys) == 1, f"{path.name}: one configuration per file"
        numbers = sorted(e["episode"] for e in episodes)
        assert numbers == list(range(len(numbers))), f"{path.name}: episodes 0..n-1 without gaps"
        config = episodes[0]["config"]
        name = "_".join(str(config[k]) for k in ("task", "split", "cost", "perception")).replace("+", "-")
        if "sp_weights" in config:  # a non-default SP weight set is named too (gpp eval writes it unnamed)
            name += f"_{config['sp_weights']}"
        assert path.name == f"{name}.jsonl"
        # every committed column was perceived with the previous completer and the "dgcnn" segmenter set (the
        # default until the eighteenth session)
        assert config["perception_weights"] == weights, path.name
        if config["cost"] == "sp":  # and the SP networks by digest (re-keyed in the nineteenth session)
            sp_set = config["sp_weights"]
            sp = {k: weights_digest(default_sp_weights(k, weights=sp_set)) for k in ("grasp", "place")}
            assert config["sp_networks"] == sp, path.name
        counts[path.name] = len(episodes)
    assert {name: counts.get(name) for name in EPISODES} == EPISODES


def _with_committed_completer(config: dict) -> dict:
    weights = {**config["perception_weights"], "completion": COMMITTED_COMPLETER}
    return {**config, "perception_weights": weights}


def test_committed_step_column_is_keyed_by_its_command_and_never_resumed_by_the_shipped_completer():
    """The gpp eval command that docs/episodes.md gives for the packing Step column, with
    --segmenter-weights dgcnn, keys its episodes exactly as the committed file does but for the completer's
    digest (the command with --completer-weights <the previous completer> resumes it); with the shipped
    completer it starts a new column instead of mixing with the committed one."""
    from gpp.evaluation.episodes import EpisodeConfig

    assert weights_digest(perception_weights("completion")) != COMMITTED_COMPLETER
    episodes, _ = complete_records(read_records(RESULTS / "packing_test1_step_full.jsonl")[0])
    command = dict(task="packing", cost="step", perception="full", split="test1", iterations=5)
    command.update(grasps_per_iteration=100, temporary_places_per_iteration=1, motion_planning=False)
    dgcnn = EpisodeConfig(**command, segmenter_weights="dgcnn").results_config(0)
    assert config_key(_with_committed_completer(dgcnn)) == config_key(episodes[0]["config"])
    assert config_key(dgcnn) != config_key(episodes[0]["config"])
    assert config_key(EpisodeConfig(**command).results_config(0)) != config_key(episodes[0]["config"])


def test_committed_sp_column_is_keyed_by_its_command_with_the_current_grasp_input():
    """The SP column (narrow SP set, keyed by the SP networks' digests as well) was rerun in the twenty-fourth
    session with the planner's current SP grasp input (the training data's, since the twenty-third session):
    its command, with the previous completer, keys it exactly; keyed without the input's version (as the
    twenty-third session's column of the old input was) or with the default SP set, it differs."""
    from gpp.evaluation.episodes import SP_GRASP_INPUT, EpisodeConfig

    episodes, _ = complete_records(read_records(RESULTS / "packing_test1_sp_full_narrow.jsonl")[0])
    committed = episodes[0]["config"]
    assert committed["sp_grasp_input"] == SP_GRASP_INPUT
    # float32: the column's dtype (the default before "auto"); bfloat16 would be a configuration of its own
    command = dict(task="packing", cost="sp", perception="full", split="test1", iterations=5)
    command.update(grasps_per_iteration=100, temporary_places_per_iteration=1, motion_planning=False)
    command.update(sp_dtype="float32")
    narrow = EpisodeConfig(**command, segmenter_weights="dgcnn", sp_weights="narrow").results_config(0)
    narrow = _with_committed_completer(narrow)
    assert config_key(narrow) == config_key(committed)
    old_input = {k: v for k, v in narrow.items() if k != "sp_grasp_input"}
    assert config_key(old_input) != config_key(committed)
    in_bfloat16 = EpisodeConfig(
        **command | dict(sp_dtype="bfloat16"), segmenter_weights="dgcnn", sp_weights="narrow"
    )
    assert config_key(_with_committed_completer(in_bfloat16.results_config(0))) != config_key(committed)
    default_sp = EpisodeConfig(**command, segmenter_weights="dgcnn").results_config(0)
    assert config_key(_with_committed_completer(default_sp)) != config_key(committed)
