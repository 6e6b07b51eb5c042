"""Offline generators of synthetic data in the published on-disk formats.

Usage: ``python -m multibody.data.generate KIND --out DIR --scenes N --seed S``.
Each KIND lives in its own module exposing ``generate(out: Path, scenes: int, seed: int,
**options) -> None``; :func:`generate` forwards keyword options (a dataset config's extra
``generate:`` keys, e.g. ``flow_noise: {...}``) to it and refuses ones it does not take.
"""

from __future__ import annotations

import argparse
import importlib
import inspect
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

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


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("kind", choices=sorted(GENERATORS))
    parser.add_argument("--out", required=True, help="output dataset root")
    parser.add_argument("--scenes", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    start = time.perf_counter()
    out = generate(args.kind, args.out, args.scenes, args.seed)
    print(f"wrote {args.scenes} {args.kind} scenes to {out} in {time.perf_counter() - start:.1f}s")


if __name__ == "__main__":
    main()
