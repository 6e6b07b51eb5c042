"""Generation speed of the scene generators, as JSON seconds per 100 scenes.

Usage: ``python benchmarks/generate_speed_scenes.py [--scenes 5] [--seed 0]``. Each generator
writes ``--scenes`` scenes into a temporary folder after a one-scene warm-up; the time is
scaled to 100 scenes.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import torch

from multibody.data.generate import generate

KINDS: tuple[str, ...] = ("rooms", "rooms_single_view", "traffic")


def seconds_per_100(kind: str, scenes: int, seed: int) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        generate(kind, Path(tmp) / "warmup", 1, seed)  # first-call costs (imports, open3d) out
        start = time.perf_counter()
        generate(kind, Path(tmp) / kind, scenes, seed)
        return (time.perf_counter() - start) * 100 / scenes


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=5, help="scenes timed per generator")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    result = {
        "seconds_per_100_scenes": {
            k: round(seconds_per_100(k, args.scenes, args.seed), 2) for k in KINDS
        },
        "scenes_timed": args.scenes,
        "cpu_threads": torch.get_num_threads(),
        "cpu_count": os.cpu_count(),
    }
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
