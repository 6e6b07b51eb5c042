"""Time of one ``segment`` call of each classical baseline (``conf/model/<name>.yaml``).

Usage: ``python benchmarks/baselines.py [--points 512 8192] [--repeats 5] [--target 0.5]``.
The cloud is three 0.4-wide boxes 1 apart, each moved by its own translation, and each
baseline is composed as ``python eval.py model=<name> dataset=articulated`` builds it
(SAPIEN's scale: ``unit`` is the dataset's flow threshold, 0.01); clouds above
a baseline's ``max_points`` are clustered on a subset and propagated, as in evaluation. One
untimed call first (imports, BLAS threads), then the median of ``repeats`` calls. A line
says whether each baseline meets ``target`` seconds at the smallest cloud size (the budget
for the study's per-scene evaluation); the last line printed is JSON
``{"<baseline>@<points>": seconds}``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np
from hydra import compose, initialize_config_dir
from hydra.utils import instantiate

from multibody.baselines.common import ClusteringBaseline

CONF = Path(__file__).resolve().parents[1] / "conf"
BASELINES = ("dbscan", "ward", "ssc", "trajaffn")
BOX_CENTRES = np.array([[-0.5, 0.0, 0.0], [0.5, 0.0, 0.0], [0.0, 0.6, 0.2]])
BOX_MOTIONS = np.array([[0.05, 0.0, 0.0], [0.0, 0.06, 0.0], [-0.04, 0.0, 0.05]])


def boxes_scene(points: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Points (N, 3) in three boxes and their flow (N, 3): one translation per box."""
    rng = np.random.default_rng(seed)
    box = rng.integers(0, len(BOX_CENTRES), points)
    xyz = BOX_CENTRES[box] + rng.uniform(-0.2, 0.2, (points, 3))
    return xyz, BOX_MOTIONS[box] + rng.normal(0.0, 0.002, (points, 3))


def make_baseline(name: str) -> ClusteringBaseline:
    """The baseline of ``conf/model/<name>.yaml`` as evaluation on ``articulated`` builds it."""
    with initialize_config_dir(version_base="1.3", config_dir=str(CONF)):
        cfg = compose("eval", overrides=[f"model={name}", "dataset=articulated", "seed=0"])
    return instantiate(cfg.model.module.baseline)


def main(argv: list[str] | None = None) -> dict[str, float]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, nargs="+", default=[512, 8192])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--target", type=float, default=0.5, help="seconds per call")
    args = parser.parse_args(argv)
    results = {}
    for name in BASELINES:
        baseline = make_baseline(name)
        for points in sorted(args.points):
            xyz, flow = boxes_scene(points)
            baseline.segment(xyz, flow)
            times = []
            for _ in range(args.repeats):
                start = time.perf_counter()
                baseline.segment(xyz, flow)
                times.append(time.perf_counter() - start)
            seconds = results[f"{name}@{points}"] = round(statistics.median(times), 4)
            print(f"{name}, {points} points: {seconds:.3f} s (median of {args.repeats})")
        smallest = results[f"{name}@{min(args.points)}"]
        verdict = "meets" if smallest < args.target else "MISSES"
        print(f"{name} {verdict} the target of {args.target} s at {min(args.points)} points")
    print(json.dumps(results))
    return results


if __name__ == "__main__":
    main()
