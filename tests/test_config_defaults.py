"""Code defaults equal config defaults, for the components that the default configs build.

Scope: the configs that ``conf/train.yaml`` and ``conf/eval.yaml`` compose without overrides,
i.e. the default of each group in their defaults lists and the configs that one includes
(model=ours_unsup with net=epn and loss=unsupervised, dataset=articulated,
flow_source=precomputed, motion=icp, callbacks=default, ...). For every node there whose
``_target_`` is in this package, each key the config sets must equal the Python default of
that parameter, where the callable has one (``**kwargs`` followed to the base classes'
``__init__`` and, for a datamodule, to its ``dataset_class``): code that builds a component by
hand then gets the configured one.

Not checked: interpolations (``${...}``: the value is another node's), nested ``_target_``
nodes (checked as nodes of their own), third-party targets (Lightning, torch: the configs set
their options on purpose), the datamodule keys of :data:`DATASET_PROTOCOL`, and every config
that a defaults list does not select: variants that override a default on purpose
(``conf/model/net/epn_authors.yaml``, ``conf/motion/kabsch.yaml``, the other datasets and
models, ``conf/experiment``) and opt-in components (``conf/postprocess``, other flow sources,
``callbacks=[default,render]``).
"""

from __future__ import annotations

import inspect
from collections.abc import Iterator
from typing import Any

import pytest
from hydra.utils import get_object
from omegaconf import OmegaConf

from tests.helpers import compose_config

#: this package's callables; the rest are third-party
OURS = "multibody."
#: datamodule options whose code default (None) is the loader's fallback for the published
#: layout (its own view pairs, no generated data, the training batch size), where each dataset
#: config states its protocol instead (OGC's pairs in both directions, the generated set)
DATASET_PROTOCOL = {"train_view_pairs", "test_motion_pairs", "generate", "eval_batch_size"}
#: components the walk must reach, so that a change of layout cannot empty the check
EXPECTED = {
    "multibody.models.MultibodyNet",
    "multibody.models.EPNBackbone",
    "multibody.models.InvariantSegHead",
    "multibody.models.EquivariantMotionHead",
    "multibody.training.UnsupervisedLoss",
    "multibody.training.MultibodyModule",
    "multibody.training.schedules.sample_step_decay",
    "multibody.training.callbacks.ColdStartFlowIngest",
    "multibody.training.callbacks.OnlineFlowUpdate",
    "multibody.training.callbacks.ConsensusReweighting",
    "multibody.motion.PartMotionEstimator",
    "multibody.flow.PrecomputedFlow",
    "multibody.data.sapien.SapienDataModule",
    "multibody.data.common.Augmentation",
}


def target_nodes(node: Any, path: str = "") -> Iterator[tuple[str, dict]]:
    """(dotted path, node) of every mapping with a ``_target_`` in a plain config tree."""
    if isinstance(node, dict):
        if "_target_" in node:
            yield path, node
        for key, value in node.items():
            yield from target_nodes(value, f"{path}.{key}" if path else str(key))
    elif isinstance(node, list):
        for i, value in enumerate(node):
            yield from target_nodes(value, f"{path}[{i}]")


def python_defaults(target: str) -> dict[str, Any]:
    """The keyword defaults a ``_target_`` callable takes, through ``**kwargs`` as well."""
    obj = get_object(target)
    chain = [obj]
    if inspect.isclass(obj):
        # a subclass's own __init__ first; its **kwargs reach the base classes' (and a
        # datamodule's options reach its dataset class)
        chain = [vars(c)["__init__"] for c in obj.__mro__ if "__init__" in vars(c)]
        if getattr(obj, "dataset_class", None) is not None:
            chain.append(obj.dataset_class.__init__)
    defaults: dict[str, Any] = {}
    for function in chain:
        try:
            parameters = inspect.signature(function).parameters.values()
        except (TypeError, ValueError):  # builtins without a signature
            continue
        for p in parameters:
            if p.default is not inspect.Parameter.empty:
                defaults.setdefault(p.name, p.default)
    return defaults


def plain(value: Any) -> Any:
    """Tuples as lists, so that a config's [-1] equals a code default (-1,)."""
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    return value


def has_interpolation(value: Any) -> bool:
    if isinstance(value, str):
        return "${" in value
    if isinstance(value, (list, tuple)):
        return any(has_interpolation(v) for v in value)
    if isinstance(value, dict):
        return any(has_interpolation(v) for v in value.values())
    return False


def compared_keys(path: str, node: dict) -> Iterator[tuple[str, Any, Any]]:
    """(key, config value, code default) of each key of ``node`` that the check compares."""
    defaults = python_defaults(node["_target_"])
    for key, value in node.items():
        if key.startswith("_") or key not in defaults or has_interpolation(value):
            continue
        if isinstance(value, dict) and "_target_" in value:
            continue
        if path == "dataset.datamodule" and key in DATASET_PROTOCOL:
            continue
        yield key, value, defaults[key]


def default_config_nodes(config: dict) -> list[tuple[str, dict]]:
    """This package's ``_target_`` nodes of a composed config (``hydra`` left out)."""
    return [(path, node) for path, node in target_nodes({k: v for k, v in config.items()
                                                         if k != "hydra"})
            if node["_target_"].startswith(OURS)]  # fmt: skip


def mismatches(nodes: list[tuple[str, dict]]) -> list[str]:
    return [f"{path}.{key}: config {value!r}, {node['_target_']} default {default!r}"
            for path, node in nodes for key, value, default in compared_keys(path, node)
            if plain(value) != plain(default)]  # fmt: skip


def composed(name: str, tmp_path) -> dict:
    cfg = compose_config([], tmp_path, name)
    return OmegaConf.to_container(cfg, resolve=False)


@pytest.mark.parametrize("name", ["train", "eval"])
def test_default_configs_set_the_code_defaults(name, tmp_path):
    nodes = default_config_nodes(composed(name, tmp_path))
    assert mismatches(nodes) == []
    reached = {node["_target_"] for _, node in nodes}
    # eval.py's default callbacks are none
    callbacks = {t for t in EXPECTED if ".callbacks." in t}
    assert (EXPECTED - callbacks if name == "eval" else EXPECTED) <= reached
    assert sum(1 for path, node in nodes for _ in compared_keys(path, node)) >= 50


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("model.net.seg_head.position_encoding", True),  # the node's own signature
        ("callbacks.online_flow_update.start_epoch", 0),
        ("model.loss.merge_weight", 1.0),
        ("dataset.datamodule.min_parts", 3),  # PairDataModule's, through **options
        ("dataset.datamodule.flow_method", "nsfp"),  # the dataset class's
    ],
)
def test_a_config_value_off_its_code_default_is_reported(key, value, tmp_path):
    """The check is not vacuous: one value moved off its default, on each lookup path."""
    config = OmegaConf.create(composed("train", tmp_path))
    OmegaConf.update(config, key, value)
    found = mismatches(default_config_nodes(OmegaConf.to_container(config, resolve=False)))
    assert len(found) == 1 and found[0].startswith(f"{key}: config {value!r}")
