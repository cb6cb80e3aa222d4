"""Fuzzing the fleet file and ``--set`` (issue: never crash, never lie): any value at any key,
any YAML document, any bytes. Each either loads, and then flies on the mock, or is one
ConfigError (exit 2): never another exception, a hang or unbounded memory."""

from __future__ import annotations

import io
import tempfile
import typing
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydantic import BaseModel

from gcs.config import ConfigError, FleetConfig, load_fleet
from gcs.run import RunOptions, run_fleet

ROOT = Path(__file__).resolve().parents[1]
FLEET = ROOT / "fleet.yaml"


def dotted_keys(model: type[BaseModel], prefix: str = "") -> list[str]:
    """Every key of the schema by its dotted path (a list's first item for lists of models)."""
    keys = []
    for name, field in model.model_fields.items():
        key = prefix + (field.alias or name)
        keys.append(key)
        for inner in _models_in(field.annotation):
            is_list = typing.get_origin(field.annotation) is list or "list" in str(field.annotation)
            keys += dotted_keys(inner, f"{key}.0." if is_list else f"{key}.")
    return keys


def _models_in(annotation: object) -> list[type[BaseModel]]:
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    return [m for arg in typing.get_args(annotation) for m in _models_in(arg)]


KEYS = dotted_keys(FleetConfig)
ODD = st.sampled_from(
    ["nan", "inf", "-inf", "1e308", "-1e308", "1e-320", "-1", "0", "[]", "{}", "~", "''", "[nan, nan]", "[1e9, 1e9]",
     "&a [*a, *a]", "!!binary AAAA", "[[[[[[[[]]]]]]]]", "yes", "0x7fffffff", "99999999999999999999"]
)  # fmt: skip
SCALARS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-(2**70), 2**70),
    st.booleans(),
    st.none(),
    st.text(max_size=12),
)
VALUES = st.one_of(ODD, SCALARS.map(lambda v: yaml.safe_dump(v).strip().removesuffix("...").strip() or "''"))


def flies(config: FleetConfig) -> None:
    """A loaded fleet file runs, briefly, on the mock: what loads must not crash later."""
    with tempfile.TemporaryDirectory() as tmp:
        options = RunOptions(mock=True, duration=0.2, rrd=Path(tmp) / "r.rrd", quiet=True)
        summary, status = run_fleet(config, options, out=io.StringIO())
    assert status == 0 and summary["ticks"] >= 1


def test_the_keys_cover_the_schema():
    assert {"run.duration", "controller.basis.n", "uavs.0.start", "region.polygon", "sim.faults.links.0.loss"} <= set(
        KEYS
    )


@pytest.mark.slow(seconds=3)
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(st.sampled_from(KEYS), VALUES), min_size=1, max_size=3))
def test_any_override_loads_or_is_a_config_error(overrides):
    try:
        config = load_fleet(FLEET, [f"{key}={value}" for key, value in overrides])
    except ConfigError as exc:
        assert str(exc)
        return
    flies(config)


YAML_TREES = st.recursive(
    SCALARS | st.floats(allow_nan=True, allow_infinity=True),
    lambda children: (
        st.lists(children, max_size=4) | st.dictionaries(st.sampled_from([*KEYS, "x"]), children, max_size=4)
    ),
    max_leaves=20,
)


@settings(max_examples=150, deadline=None)
@given(YAML_TREES)
def test_any_yaml_document_loads_or_is_a_config_error(tree):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "fleet.yaml"
        path.write_text(yaml.safe_dump(tree))
        try:
            load_fleet(path)
        except ConfigError as exc:
            assert str(exc)


@settings(max_examples=100, deadline=None)
@given(st.binary(max_size=2000))
def test_any_bytes_as_a_fleet_file_are_a_config_error(data):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "fleet.yaml"
        path.write_bytes(data)
        try:
            load_fleet(path)
        except ConfigError as exc:
            assert str(exc)
