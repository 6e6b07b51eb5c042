"""Offline generators of synthetic data in the published on-disk formats.

Usage: ``python -m multibody.data.generate KIND --out DIR --scenes N --seed S``.
Each KIND lives in its own module exposing ``generate(out: Path, scenes: int, seed: int) -> None``.
"""

from __future__ import annotations

import argparse
import importlib
import time
from pathlib import Path

GENERATORS: dict[str, str] = {
    "articulated": "multibody.data.articulated:generate",
    "rooms": "multibody.data.rooms:generate",
    "rooms_single_view": "multibody.data.rooms:generate_single_view",
    "traffic": "multibody.data.traffic:generate",
}


def generate(kind: str, out: str | Path, scenes: int, seed: int = 0) -> Path:
    """Write ``scenes`` scenes of ``kind`` under ``out`` and return ``out``."""
    if kind not in GENERATORS:
        raise ValueError(f"unknown generator {kind!r}; choose one of {sorted(GENERATORS)}")
    if scenes < 1:
        raise ValueError(f"--scenes must be >= 1, got {scenes}")
    module_name, func_name = GENERATORS[kind].split(":")
    func = getattr(importlib.import_module(module_name), func_name)
    out = Path(out)
    func(out, scenes, seed)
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
