"""Time and memory of the mask clean-ups (``conf/postprocess``) on KITTI-SF-sized clouds.

Usage: ``python benchmarks/postprocess.py [--points 512 8192] [--repeats 3]``. Each case
runs ``repeats`` times, each in a fresh process so that its peak resident memory is its own;
the allocator makes that peak vary from run to run (x3 at 2 threads), so the largest is
reported, with the median time. The clouds are uniform in a
30 x 3 x 30 box (a KITTI-SF scene's extent after ground removal) with hard masks: every
slot but the last holds random points, the last a 5-point sliver; radius, minimum segment
size and slot count are read from ``conf/dataset/kittisf.yaml``.
The last line printed is JSON: ``{"<function>@<points>": {"seconds": s, "peak_rss_mib": m}}``.
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

import torch
from omegaconf import OmegaConf

from multibody.geometry import split_disconnected_slots
from multibody.models import restrict_to_large_slots

SCALE = OmegaConf.load(Path(__file__).parents[1] / "conf/dataset/kittisf.yaml").scale
SCENE_EXTENT = (30.0, 3.0, 30.0)
SLIVER_POINTS = 5


def run_case(function: str, points: int) -> dict[str, float]:
    """Seconds and peak RSS growth (MiB) of one call of ``function`` on one cloud."""
    slots = SCALE.num_slots
    gen = torch.Generator().manual_seed(0)
    xyz = torch.rand(1, points, 3, generator=gen) * torch.tensor(SCENE_EXTENT)
    labels = torch.randint(0, slots - 1, (1, points), generator=gen)
    labels[:, :SLIVER_POINTS] = slots - 1
    masks = torch.nn.functional.one_hot(labels, slots).float()
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    start = time.perf_counter()
    if function == "split_disconnected_slots":
        split_disconnected_slots(xyz, masks, SCALE.component_radius)
    else:
        restrict_to_large_slots(xyz, masks, SCALE.min_segment_points)
    seconds = time.perf_counter() - start
    grown = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before  # KiB on Linux
    return {"seconds": round(seconds, 3), "peak_rss_mib": round(grown / 1024, 1)}


def main(argv: list[str] | None = None) -> dict[str, dict[str, float]]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, nargs="+", default=[512, 8192])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--case", nargs=2, metavar=("FUNCTION", "POINTS"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.case:  # the child process of one case
        result = run_case(args.case[0], int(args.case[1]))
        print(json.dumps(result))
        return {}
    results = {}
    for function in ("split_disconnected_slots", "restrict_to_large_slots"):
        for points in args.points:
            runs = [
                json.loads(subprocess.run(
                    [sys.executable, __file__, "--case", function, str(points)],
                    check=True, capture_output=True, text=True,
                ).stdout.splitlines()[-1])
                for _ in range(args.repeats)
            ]  # fmt: skip
            r = results[f"{function}@{points}"] = {
                "seconds": statistics.median(run["seconds"] for run in runs),
                "peak_rss_mib": max(run["peak_rss_mib"] for run in runs),
            }
            print(f"{function}, {points} points: {r['seconds']:.2f} s, peak RSS "
                  f"+{r['peak_rss_mib']:.0f} MiB (median, largest of {args.repeats})")  # fmt: skip
    print(json.dumps(results))
    return results


if __name__ == "__main__":
    main()
