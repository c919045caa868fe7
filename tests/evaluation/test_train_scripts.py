"""The command-line overrides of train/perception_train.py reach the recipe it runs."""

from _eval_scripts import load_train_script

from gpp.perception.recipes import get_recipe


def test_perception_train_overrides_reach_the_recipe():
    script = load_train_script("perception_train")
    args = script.Args(
        recipe="tiny", shape_batch_size=7, coverage_weight=2.5, shape_seconds=9.0, uncertainty_steps=40
    )
    recipe = script.recipe_from_args(args)
    assert recipe.shape_training.batch_size == 7
    assert recipe.shape_training.coverage_weight == 2.5
    assert recipe.shape_training.max_seconds == 9.0
    assert recipe.uncertainty_training.steps == 40
    assert recipe.uncertainty_training.coverage_weight == 1.0
    default = script.recipe_from_args(script.Args(recipe="tiny"))
    assert default.shape_training == get_recipe("tiny").shape_training
