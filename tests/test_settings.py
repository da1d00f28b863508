"""Settings on the command line (:func:`goag.settings.settings_from_args`) and the changes between
settings values, on the planner's own settings: every field a flag, optional settings switched
off by a choice, and every rejected input one ``error:`` line with exit status 2."""

from __future__ import annotations

from dataclasses import dataclass, field

import pytest

from goag.plan.closing import ClosingConfig
from goag.plan.optimize import OptimizeConfig
from goag.plan.planner import PlannerConfig
from goag.settings import carry_changes, changed_settings, format_changes, settings_from_args


@dataclass(frozen=True)
class Command:
    """A command with planner settings, as `goag plan` has."""

    num: int = 3
    planner: PlannerConfig = field(default_factory=PlannerConfig)


def _parse(*args: str) -> Command:
    return settings_from_args(Command, list(args), prog="goag test")


def test_every_planner_field_is_a_flag_of_its_nested_path() -> None:
    cmd = _parse(
        "--planner.tau", "1", "--planner.surface-gate", "None", "--planner.optimizer.iterations", "3",
        "--planner.contact-source", "random", "--planner.no-force-closure", "--planner.friction.mu", "0.5",
    )  # fmt: skip
    assert cmd.planner.tau == 1.0 and isinstance(cmd.planner.tau, float) and cmd.planner.surface_gate is None
    assert cmd.planner.optimizer.iterations == 3 and cmd.planner.contact_source == "random"
    assert cmd.planner.force_closure is False and cmd.planner.friction.mu == 0.5
    assert cmd.planner.optimizer.lr == OptimizeConfig().lr and cmd.num == 3
    assert _parse() == Command()


def test_closing_is_tuned_by_its_flags_and_switched_off_by_a_choice_anywhere() -> None:
    assert _parse("--planner.closing.touch", "0.002").planner.closing == ClosingConfig(touch=0.002)
    assert _parse("planner.closing:none").planner.closing is None
    # The choice takes the other flags before or after it.
    late = _parse("planner.closing:none", "--planner.tau", "0.7", "--num", "5")
    early = _parse("--num", "5", "--planner.tau", "0.7", "planner.closing:none")
    assert late == early and late.planner.closing is None and late.planner.tau == 0.7 and late.num == 5


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("--planner.tau", "-1"), "PlannerConfig: tau must be in [0, 1]"),  # __post_init__
        (("--planner.optimizer.penetration-margin", "-1"), "OptimizeConfig: penetration_margin must be >= 0"),
        (("--planner.closing.touch", "1"), "ClosingConfig: touch must be in [-0.005, 0.01] m, got 1.0"),
        (
            ("--planner.tau", "banana"),
            "--planner.tau: expected FLOAT; could not convert string to float: 'banana'",
        ),
        (("--planner.max-tries", "2.5"), "--planner.max-tries: expected INT"),
        (
            ("--planner.contact-source", "randm"),
            "PlannerConfig.contact_source must be one of 'cvae', 'random'; got 'randm'",
        ),
        (
            ("--planner.optimizer.iters", "4"),
            "unrecognized arguments --planner.optimizer.iters 4; did you mean --planner.optimizer.iterations?",
        ),
        (("--planner.tau",), "--planner.tau expects FLOAT"),
    ],
)
def test_a_bad_value_is_one_line_naming_it_and_exit_status_2(
    args: tuple[str, ...], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as done:
        _parse(*args)
    assert done.value.code == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert message in lines[0], (message, lines[0])


def test_help_lists_the_nested_flags_once(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as done:
        _parse("--help")
    assert done.value.code == 0
    text = capsys.readouterr().out
    assert "--planner.optimizer.iterations" in text and "planner.closing:none" in text
    assert "--planner.no-force-closure" in text and "--planner.force-closure " not in text


def test_a_default_instance_sets_what_is_not_given() -> None:
    base = PlannerConfig(tau=0.5, optimizer=OptimizeConfig(iterations=7))
    cfg = settings_from_args(PlannerConfig, ["--optimizer.lr", "0.01"], default=base)
    assert cfg == PlannerConfig(tau=0.5, optimizer=OptimizeConfig(iterations=7, lr=0.01))


def test_changes_from_the_defaults_are_named_by_path_and_carried_onto_other_settings() -> None:
    defaults = PlannerConfig()
    cfg = PlannerConfig(tau=0.7, optimizer=OptimizeConfig(iterations=20), closing=None)
    changes = changed_settings(cfg, defaults)
    assert changes == {"tau": 0.7, "optimizer.iterations": 20, "closing": None}
    assert format_changes(changes) == ["tau=0.7", "optimizer.iterations=20", "closing=None"]
    assert changed_settings(defaults, defaults) == {}
    # Onto a planner's own settings: only the changed fields move, nested ones one by one.
    onto = PlannerConfig(max_tries=3, optimizer=OptimizeConfig(iterations=5, lr=0.05))
    carried = carry_changes(cfg, defaults, onto)
    assert carried == PlannerConfig(
        tau=0.7, max_tries=3, optimizer=OptimizeConfig(iterations=20, lr=0.05), closing=None
    )
    assert carry_changes(defaults, defaults, onto) is onto
    # A value that is a settings class on one side only is carried whole.
    tuned = PlannerConfig(closing=ClosingConfig(touch=0.002))
    assert carry_changes(tuned, defaults, PlannerConfig(closing=None)).closing == ClosingConfig(touch=0.002)
