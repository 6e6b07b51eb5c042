"""Time the offline data generators: seconds to write 100 scenes of each kind.

Usage: ``python benchmarks/generate_speed.py [--kinds articulated ...] [--scenes 100]``.
The last line printed is JSON:
``{"<kind>": {"seconds_per_100_scenes": s, "import_seconds": i, "scenes": n}, ...}``.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import tempfile
import time
from pathlib import Path

from multibody.data.generate import GENERATORS, generate

#: Kinds timed by default (others may be named with --kinds).
DEFAULT_KINDS = ["articulated"]


def time_kind(kind: str, scenes: int, seed: int) -> tuple[float, float]:
    """Seconds to import ``kind``'s module (torch, trimesh, ...: paid once per process) and
    wall-clock seconds per 100 scenes of ``kind`` written into a throw-away folder."""
    start = time.perf_counter()
    importlib.import_module(GENERATORS[kind].split(":")[0])
    imported = time.perf_counter() - start
    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        generate(kind, Path(out) / kind, scenes, seed)
        elapsed = time.perf_counter() - start
    return imported, elapsed * 100 / scenes


def main(argv: list[str] | None = None) -> dict[str, dict[str, float]]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--kinds", nargs="+", default=DEFAULT_KINDS)
    parser.add_argument("--scenes", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    results = {}
    for kind in args.kinds:
        imported, seconds = time_kind(kind, args.scenes, args.seed)
        results[kind] = {
            "seconds_per_100_scenes": round(seconds, 3),
            "import_seconds": round(imported, 3),
            "scenes": args.scenes,
        }
        print(
            f"{kind}: {seconds:.2f} s per 100 scenes, {imported:.2f} s to import "
            f"({os.cpu_count()} CPUs visible)"
        )
    print(json.dumps(results))
    return results


if __name__ == "__main__":
    main()
