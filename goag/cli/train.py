"""``goag train``: train a gripper's networks with a :class:`~goag.learn.recipe.TrainingRecipe`."""

from __future__ import annotations

import tyro

from ..learn.recipe import TrainingRecipe, train_gripper


def run(args: list[str]) -> None:
    """``goag train`` with the arguments after ``train``: the recipe's fields as flags."""
    train_gripper(tyro.cli(TrainingRecipe, args=args, prog="goag train"))
