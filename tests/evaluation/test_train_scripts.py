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


def test_sp_train_overrides_reach_the_recipe():
    from gpp.perception.success_recipes import get_recipe as get_sp_recipe

    script = load_train_script("sp_train")
    args = script.Args(
        recipe="tiny",
        shards=(5, 2, 1, 1),
        grasps_per_object=96,
        places_per_object=6,
        grasp_steps=30,
        mirror_augment=True,
    )
    recipe = script.recipe_from_args(args)
    assert recipe.shards == (5, 2, 1, 1)
    train = recipe.data_config("train")
    assert (train.grasps_per_object, train.places_per_object, train.num_shards) == (96, 6, 5)
    assert recipe.data_config("val").grasps_per_object == 96
    assert recipe.grasp_train.steps == 30 and recipe.mirror_augment
    default = script.recipe_from_args(script.Args(recipe="tiny"))
    assert default == get_sp_recipe("tiny")
