"""Offline generators of synthetic data in the published on-disk formats.

Usage::

    python -m multibody.data.generate KIND --out DIR [--scenes N] [--seed S] [KEY=VALUE ...]
    python -m multibody.data.generate --dataset NAME --out DIR [--scenes N] [--seed S] \\
        [KEY=VALUE ...]

Each KIND lives in its own module exposing ``generate(out: Path, scenes: int, seed: int,
**options) -> None``; :func:`generate` forwards keyword options (a dataset config's extra
``generate:`` keys, e.g. ``flow_noise: {...}``) to it and refuses ones it does not take.
``KEY=VALUE`` options are those keyword options, in OmegaConf's dotted form
(``noise.outlier_fraction=0``, ``split_categories.test=[microwave]``). ``--dataset NAME``
writes what ``python train.py dataset=NAME`` would generate on first use: the
``datamodule.generate`` block of ``conf/dataset/NAME.yaml``, the options merged into it."""

from __future__ import annotations

import argparse
import importlib
import inspect
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import yaml
from hydra.errors import MissingConfigException
from hydra.utils import instantiate
from omegaconf import OmegaConf, open_dict

from multibody.config import compose_run

GENERATORS: dict[str, str] = {
    "articulated": "multibody.data.articulated:generate",
    "rooms": "multibody.data.rooms:generate",
    "rooms_single_view": "multibody.data.rooms:generate_single_view",
    "traffic": "multibody.data.traffic:generate",
}
#: The leading parameters every generator takes positionally (not options).
_POSITIONAL = ("out", "scenes", "seed")


def generator_options(func: Callable[..., None]) -> list[str]:
    """Names of the keyword options of a generator ``func(out, scenes, seed, ...)``."""
    params = list(inspect.signature(func).parameters.values())[len(_POSITIONAL) :]
    keyword = (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
    return [p.name for p in params if p.kind in keyword]


def generate(kind: str, out: str | Path, scenes: int, seed: int = 0, **options: Any) -> Path:
    """Write ``scenes`` scenes of ``kind`` under ``out`` and return ``out``.

    ``options`` go to the kind's generator as keyword arguments (e.g. ``num_points``); an
    option it does not take is a ``TypeError`` naming it, raised before anything is written.
    """
    if kind not in GENERATORS:
        raise ValueError(f"unknown generator {kind!r}; choose one of {sorted(GENERATORS)}")
    if scenes < 1:
        raise ValueError(f"--scenes must be >= 1, got {scenes}")
    module_name, func_name = GENERATORS[kind].split(":")
    func = getattr(importlib.import_module(module_name), func_name)
    accepted = generator_options(func)
    unknown = sorted(set(options) - set(accepted))
    if unknown:
        raise TypeError(
            f"generator {kind!r} ({GENERATORS[kind]}) got unknown keyword argument(s) "
            f"{unknown}; it takes {sorted(accepted)}"
        )
    out = Path(out)
    func(out, scenes, seed, **options)
    return out


def generate_dataset(name: str, out: str | Path, scenes: int | None = None,
                     seed: int | None = None, **options: Any) -> tuple[list[str], bool]:
    """Write what ``python train.py dataset=<name>`` generates on first use into ``out`` (its
    ``datamodule.generate`` block, ``scenes`` / ``seed`` / ``options`` merged in), through the
    dataset's own DataModule, so that the data is where and what that config reads. Data
    already at ``out`` is left as it is, checked as training checks it (a mismatch raises).

    Returns the ``train.py`` overrides that train on it, and whether anything was written.
    """
    out = Path(out).resolve()
    try:
        cfg = compose_run("train", [f"dataset={name}", f"dataset.datamodule.root={out}"], out)
    except MissingConfigException as err:
        raise ValueError(f"no dataset config {name!r} under conf/dataset/ ({err})") from err
    block = cfg.dataset.datamodule.get("generate")
    if block is None:
        raise ValueError(f"dataset={name} reads a real dataset (its config has no "
                         f"datamodule.generate block); nothing to generate")
    given = {"scenes": scenes, "seed": seed, **options}
    with open_dict(cfg):
        for key, value in given.items():
            if value is not None:
                OmegaConf.update(block, key, value, merge=True)
    datamodule = instantiate(cfg.dataset.datamodule)
    present = datamodule.is_present()
    datamodule.prepare_data()
    overrides = [f"dataset={name}", f"dataset.datamodule.root={out}",
                 *(f"++dataset.datamodule.generate.{key}={value}"
                   for key, value in dotted(given).items())]
    return overrides, not present


def dotted(options: dict[str, Any], prefix: str = "") -> dict[str, str]:
    """Nested options -> ``{"noise.outlier_fraction": "0", ...}``, the values as Hydra's
    override grammar reads them back (lists as YAML flow sequences); ``None`` values left out."""
    flat: dict[str, str] = {}
    for key, value in options.items():
        if value is None:
            continue
        if isinstance(value, dict):
            flat.update(dotted(value, f"{prefix}{key}."))
        elif isinstance(value, list | tuple):
            flat[prefix + key] = yaml.safe_dump(list(value), default_flow_style=True).strip()
        else:
            flat[prefix + key] = str(value)
    return flat


def parse_options(pairs: list[str]) -> dict[str, Any]:
    """``["noise.outlier_fraction=0", "num_points=256"]`` -> nested keyword options (values
    read as YAML, as OmegaConf reads a dotted list)."""
    bad = [pair for pair in pairs if "=" not in pair or pair.startswith("=")]
    if bad:
        raise ValueError(f"options must be KEY=VALUE, got {bad}")
    return OmegaConf.to_container(OmegaConf.from_dotlist(pairs))


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("words", nargs="*", metavar="KIND | KEY=VALUE",
                        help=f"the generator ({', '.join(sorted(GENERATORS))}; or --dataset), "
                             f"then generator options, e.g. noise.outlier_fraction=0")
    parser.add_argument("--dataset", help="a conf/dataset/ config whose generate block to use")
    parser.add_argument("--out", required=True, help="output dataset root")
    parser.add_argument("--scenes", type=int, help="default: 100, or the dataset config's")
    parser.add_argument("--seed", type=int, help="default: 0, or the dataset config's")
    args = parser.parse_intermixed_args(argv)
    kinds = [word for word in args.words if "=" not in word]
    if len(kinds) + (args.dataset is not None) != 1:
        parser.error("give either one KIND or --dataset NAME")
    if kinds and kinds[0] not in GENERATORS:
        parser.error(f"unknown KIND {kinds[0]!r}; choose one of {sorted(GENERATORS)}")
    try:
        options = parse_options([word for word in args.words if "=" in word])
    except ValueError as err:
        parser.error(str(err))
    start = time.perf_counter()
    if args.dataset is not None:
        overrides, written = generate_dataset(args.dataset, args.out, args.scenes, args.seed,
                                              **options)
        what = "wrote" if written else "kept the data already at (nothing written)"
        print(f"dataset={args.dataset}: {what} {Path(args.out).resolve()} "
              f"({time.perf_counter() - start:.1f}s); train on it with:\n"
              f"  python train.py {' '.join(overrides)}")
        return
    scenes = 100 if args.scenes is None else args.scenes
    out = generate(kinds[0], args.out, scenes, 0 if args.seed is None else args.seed,
                   **options)
    print(f"wrote {scenes} {kinds[0]} scenes to {out} in {time.perf_counter() - start:.1f}s")


if __name__ == "__main__":
    main()
