"""LimoConfig: its groups, the names parameters are addressed by, and a check on every field."""

import dataclasses
import re

import pytest

from limo_py.config import GA_PARAMETERS, GROUPS, BundleAdjustmentConfig, LimoConfig, parse_overrides


def _fields():
    return [(group, field) for group, cls in GROUPS.items() for field in dataclasses.fields(cls)]


def _bad_values(field: dataclasses.Field) -> list:
    """Values each field must refuse: the wrong type, and just outside each bound it declares."""
    kind, meta = type(field.default), field.metadata
    if kind is bool:
        return [1, "yes", None]
    if kind is str:
        return ["no-such-choice", 1]
    if kind is tuple:
        return ["24", (24, "26"), (1.5,), 24]
    values = ["1", None, True, float("nan"), float("inf")]
    if kind is int:
        values.append(float(field.default) + 0.5)
    if meta["ge"] is not None:
        values.append(meta["ge"] - 1 if kind is int else meta["ge"] - 1e-9)
    if meta["gt"] is not None:
        values.append(meta["gt"])
    if meta["le"] is not None:
        values.append(meta["le"] + 1 if kind is int else meta["le"] + 1e-9)
    return values


def test_every_field_declares_a_check():
    for group, field in _fields():
        kind, meta = type(field.default), field.metadata
        assert kind in (bool, str, tuple, int, float), f"{group}.{field.name}"
        if kind in (int, float):
            assert meta["ge"] is not None or meta["gt"] is not None, f"{group}.{field.name} has no lower bound"
        if kind is str:
            assert field.default in meta["choices"], f"{group}.{field.name}"


@pytest.mark.parametrize(("group", "field"), _fields(), ids=[f"{g}.{f.name}" for g, f in _fields()])
def test_every_field_is_validated(group, field):
    name = f"{group}.{field.name}"
    assert LimoConfig().get(name) == field.default
    for value in _bad_values(field):
        with pytest.raises(ValueError, match="^" + re.escape(f"{name}={value!r} must be ")):
            LimoConfig().replace(**{name: value})
    # A whole number where a float is expected is taken, as a float.
    if type(field.default) is float and field.default == int(field.default):
        accepted = LimoConfig().replace(**{name: int(field.default)}).get(name)
        assert type(accepted) is float and accepted == field.default


def test_rules_between_fields_name_both():
    cases = [
        ({"depth.min_foreground_points": 11}, r"depth.min_foreground_points=11 must be <= depth.max_foreground_points=10"),
        ({"depth.min_depth_m": 40.0}, r"depth.min_depth_m=40.0 must be < depth.max_depth_m=30.0"),
        ({"near_depth_m": 30.0}, r"landmarks.middle_depth_m=25.0 must be > landmarks.near_depth_m=30.0"),
        ({"klt_window_px": 12}, r"tracking.klt_window_px=12 must be odd"),
    ]
    for changes, message in cases:
        with pytest.raises(ValueError, match=message):
            LimoConfig().replace(**changes)


def test_parameters_are_named_with_their_group_or_alone_where_unique():
    config = LimoConfig().replace(vegetation_weight=0.5, **{"ba.solver": "scipy", "motion.max_iterations": 7})
    assert config.landmarks.vegetation_weight == 0.5 and config.ba.solver == "scipy" and config.motion.max_iterations == 7
    assert config.ba.max_iterations == BundleAdjustmentConfig().max_iterations
    assert config.get("landmarks.vegetation_weight") == config.get("vegetation_weight") == 0.5
    with pytest.raises(
        ValueError, match=r"'max_iterations' is ambiguous; say which: motion.max_iterations or ba.max_iterations"
    ):
        LimoConfig().replace(max_iterations=3)
    with pytest.raises(ValueError, match=r"unknown LimoConfig parameter 'vegetation_weigth'; did you mean vegetation_weight"):
        LimoConfig().replace(vegetation_weigth=0.5)
    with pytest.raises(ValueError, match=r"unknown LimoConfig parameter 'ba.nothing'"):
        LimoConfig().get("ba.nothing")
    with pytest.raises(ValueError, match=r"ba=1 must be a BundleAdjustmentConfig"):
        LimoConfig(ba=1)  # type: ignore[arg-type]
    # A whole group can be replaced, and the GA's five genes are addressed by their names alone.
    assert LimoConfig().replace(ba=BundleAdjustmentConfig(solver="scipy")).ba.solver == "scipy"
    assert set(GA_PARAMETERS) <= set(LimoConfig.parameter_names(short=True))
    assert len(LimoConfig.parameter_names()) == len(_fields()) + 1  # and seed


def test_overrides_parse_python_literals_and_bare_words():
    assert parse_overrides(["vegetation_weight=0.5", "ba.enabled=False", "ba.solver=scipy", "dynamic_labels=(24, 26)"]) == {
        "vegetation_weight": 0.5,
        "ba.enabled": False,
        "ba.solver": "scipy",
        "dynamic_labels": (24, 26),
    }
    with pytest.raises(ValueError, match=r"--limo-set 'x' must look like NAME=VALUE, e.g. --limo-set vegetation_weight=0.5"):
        parse_overrides(["x"], option="--limo-set")
