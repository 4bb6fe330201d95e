"""Property-based fuzzing of every config model.

* The run config through ``load_config(None, overrides)`` with random ``--set key=value`` items (dotted keys of
  the real tree, mangled and random ones; values as YAML text: numbers, huge and non-finite ones, lists, maps,
  broken YAML, random text) and through a random YAML file: only :class:`ConfigError`, never another
  exception; a config that loads is re-validated from its own dump unchanged.
* The learned models' configs (every :class:`~swarmrt.config.learned.ModelConfig` subclass:
  ``swarmrt.predictor.model``, ``swarmrt.predictor.refine``, ``swarmrt.residual.*``) with random mappings:
  ``from_dict`` raises only ConfigError, the constructor only pydantic's ValidationError.

Derandomized with few examples for CI; ``SWARMRT_FUZZ=N`` runs N random examples per test.
"""

from __future__ import annotations

import importlib
import math
import os
import tempfile
import typing
from pathlib import Path

import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import BaseModel, ValidationError

from swarmrt.config import ConfigError, RunConfig, dump_config, load_config
from swarmrt.config.learned import ModelConfig

FUZZ = settings(
    max_examples=int(os.environ.get("SWARMRT_FUZZ", "0")) or 60
)  # the rest: the "swarmrt" profile


def _models_in(tp) -> list[type[BaseModel]]:
    """The pydantic models inside an annotation (Optional, unions, dict values, lists)."""
    if isinstance(tp, type) and issubclass(tp, BaseModel):
        return [tp]
    return [m for arg in typing.get_args(tp) for m in _models_in(arg)]


def _dotted_keys(model: type[BaseModel], prefix: str = "", depth: int = 0) -> list[str]:
    """Every dotted key of ``model``'s tree (dict-valued sections get a sample key)."""
    out = []
    for name, field in model.model_fields.items():
        key = f"{prefix}{name}"
        out.append(key)
        if depth > 4:
            continue
        origin = typing.get_origin(field.annotation)
        for sub in _models_in(field.annotation):
            if origin is dict:
                for k in ("0", "1->2", "*->0", "PlanBroadcast", "x"):
                    out += _dotted_keys(sub, f"{key}.{k}.", depth + 1)
            else:
                out += _dotted_keys(sub, f"{key}.", depth + 1)
    return out


KEYS = sorted(set(_dotted_keys(RunConfig))) + [
    f"scenario.params.{p}" for p in ("speed", "n_uav", "d_ref", "i")
]
MANGLED = st.sampled_from(KEYS).flatmap(
    lambda k: st.sampled_from(
        [k, k + ".x", k.upper(), "." + k, k + ".", k.replace(".", ".."), k.split(".")[0]]
    )
)
RANDOM_KEYS = st.text(st.sampled_from("abcdefghijklmnopqrstuvwxyz._-*>0123456789 :="), max_size=24)
ANY_KEY = st.one_of(st.sampled_from(KEYS), MANGLED, RANDOM_KEYS)

TRICKY = st.sampled_from(
    [
        "", "nan", ".nan", ".inf", "-.inf", "1e400", "1.0e+400", "-1.0e+400", "1" + "0" * 400, "-1", "0", "0.0",
        "1e-320", "true", "false", "yes", "no", "null", "~", "[", "]", "{", "}", ":", "- a", "a: b: c", "'", '"',
        "[1, 2, 3]", "[0.0, 0.0]", "[.nan, 1, 2]", "{a: 1}", "{}", "[]", "0x10", "0o17", "1_000", "2001-01-01",
        "!!python/object/apply:os.getcwd []", "&a [*a]", "[" * 200 + "]" * 200, "lockstep", "realtime", "rti",
        "ipopt", "triangle-swap", "uniform", "normal", "{p_good_to_bad: 0.5, p_bad_to_good: 0.0}", "2**63",
        "9223372036854775808", "-9223372036854775809", "\t", "%", "@x", "`x`", "? a", "|", ">",
    ]
)  # fmt: skip
NUMBERS = st.one_of(
    st.integers(min_value=-(10**30), max_value=10**30).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
)
VALUE_TEXT = st.one_of(TRICKY, NUMBERS, st.text(max_size=16))


def _item(key: str, value: str) -> str:
    return f"{key}={value}"


OVERRIDES = st.lists(
    st.one_of(st.builds(_item, ANY_KEY, VALUE_TEXT), st.text(max_size=20)), min_size=1, max_size=6
)


def _nans(x, where: str = ""):
    """Paths of NaN values in a dumped config (NaN is never a meaningful setting; inf may be: no timeout)."""
    if isinstance(x, float) and math.isnan(x):
        yield where
    elif isinstance(x, dict):
        for k, v in x.items():
            yield from _nans(v, f"{where}.{k}")
    elif isinstance(x, (list, tuple)):
        for i, v in enumerate(x):
            yield from _nans(v, f"{where}[{i}]")


def _check_loaded(cfg: RunConfig) -> None:
    """A config that loads is usable: no NaN, its tick count and scenario build, and it survives its dump."""
    assert not list(_nans(cfg.model_dump())), list(_nans(cfg.model_dump()))
    assert cfg.steps >= 0
    cfg.build_scenario()
    dumped = yaml.safe_load(dump_config(cfg))
    assert RunConfig.model_validate(dumped).model_dump() == cfg.model_dump()


SWEEP_VALUES = ["1" + "0" * 400, "1.0e+400", ".inf", ".nan", "-1", "[", "[1, 2, 3]", "{a: 1}", "null"]


def test_every_key_with_tricky_values():
    """Deterministic sweep, every dotted key of the tree x SWEEP_VALUES: what the random
    tests would find only by luck (~2k loads). Failures are collected and shown together."""
    bad: dict[str, list[str]] = {}  # failure -> the items that show it
    for key in KEYS:
        for value in SWEEP_VALUES:
            item = f"{key}={value}"
            try:
                cfg = load_config(None, [item])
            except ConfigError:
                continue
            except Exception as e:  # noqa: BLE001 - the property: nothing but ConfigError
                bad.setdefault(f"{type(e).__name__}: {str(e).splitlines()[0][:70]}", []).append(item[:50])
                continue
            try:
                _check_loaded(cfg)
            except Exception as e:  # noqa: BLE001
                why = f"loads, but {type(e).__name__}: {(str(e).splitlines() or [''])[0][:60]}"
                bad.setdefault(why, []).append(item[:50])
    lines = [f"{why} ({len(items)} items, e.g. {', '.join(items[:4])})" for why, items in bad.items()]
    assert not bad, "\n".join(lines)


@FUZZ
@given(OVERRIDES)
def test_random_overrides_raise_only_config_error(items):
    try:
        cfg = load_config(None, items)
    except ConfigError:
        return
    _check_loaded(cfg)


YAML_SCALARS = st.one_of(
    st.none(), st.booleans(), st.integers(-(10**20), 10**20), st.floats(allow_nan=True), st.text(max_size=10)
)
YAML_VALUES = st.recursive(
    YAML_SCALARS,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4),
        st.dictionaries(st.one_of(st.sampled_from(KEYS), st.text(max_size=6)), inner, max_size=4),
    ),
    max_leaves=16,
)


def _nest(pairs: list[tuple[str, object]]) -> dict:
    tree: dict = {}
    for key, value in pairs:
        node = tree
        parts = key.split(".")
        for p in parts[:-1]:
            nxt = node.get(p)
            if not isinstance(nxt, dict):
                nxt = node[p] = {}
            node = nxt
        node[parts[-1]] = value
    return tree


@FUZZ
@given(
    st.one_of(
        st.lists(st.tuples(st.sampled_from(KEYS), YAML_VALUES), max_size=6).map(_nest),
        YAML_VALUES,
        st.text(max_size=40),
    )
)
def test_random_yaml_files_raise_only_config_error(tree):
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "run.yaml"
        path.write_text(tree if isinstance(tree, str) else yaml.safe_dump(tree))
        try:
            cfg = load_config(path)
        except ConfigError:
            return
    _check_loaded(cfg)


# ---------------------------------------------------------------- learned-model configs

LEARNED_MODULES = [
    "swarmrt.residual.diffusion",
    "swarmrt.residual.gp",
    "swarmrt.residual.dnn",
    "swarmrt.residual.gpt",
    "swarmrt.predictor.model",
    "swarmrt.predictor.refine",
]


def _learned_configs() -> list[type[ModelConfig]]:
    for name in LEARNED_MODULES:
        try:
            importlib.import_module(name)
        except ImportError:  # torch missing: those configs cannot be built anyway
            continue
    out, todo = [], list(ModelConfig.__subclasses__())
    while todo:
        c = todo.pop()
        out.append(c)
        todo += c.__subclasses__()
    return sorted(set(out), key=lambda c: f"{c.__module__}.{c.__name__}")


LEARNED = _learned_configs()
LEARNED_VALUES = st.one_of(
    YAML_VALUES,
    st.sampled_from(
        [0, -1, 1, 2, 10**30, -(10**30), 1e308, float("nan"), float("inf"), (), (0,), (1, 2), "x"]
    ),
)


def test_every_learned_config_is_fuzzed():
    names = {c.__name__ for c in LEARNED}
    assert names >= {"DiffusionConfig", "GPConfig", "DNNConfig", "GPTConfig"}, names
    if importlib.util.find_spec("torch") is not None:
        assert names >= {"PredictorConfig", "RefinerConfig"}, names


@pytest.mark.parametrize("cls", LEARNED, ids=[c.__name__ for c in LEARNED])
@FUZZ
@given(st.data())
def test_learned_configs_raise_only_config_or_validation_errors(cls, data):
    names = [*cls.model_fields, "bogus"]
    d = data.draw(st.dictionaries(st.sampled_from(names), LEARNED_VALUES, max_size=len(names)))
    try:
        cfg = cls.from_dict(d, where="fuzz")
    except ConfigError:
        cfg = None
    try:
        built = cls(**d)
    except ValidationError:
        assert cfg is None
        return
    assert cfg == built
    assert cls.from_dict(built.to_dict()) == built
    not_a_map = data.draw(st.one_of(st.none(), st.integers(), st.text(max_size=4), st.lists(st.integers())))
    with pytest.raises(ConfigError):
        cls.from_dict(not_a_map)
