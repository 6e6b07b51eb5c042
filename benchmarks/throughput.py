"""Training-step throughput of MultibodyNet on CPU: forward + backward, 8 pairs of 512 points.

Usage: python benchmarks/throughput.py [--config epn] [--batch 8] [--points 512] [--steps 5]
                                       [--profile N]
Counts the FLOPs of one forward+backward with FlopCounterMode, times ``--steps`` steps
(after a warm-up), and measures torch.matmul fp32 FLOP/s (2048^3) in the same run on the same
threads. The last line is JSON with ``flops_per_s``, ``matmul_flops_per_s``, ``ratio``,
``pairs_per_s`` and ``peak_mem_gib`` (max RSS of the process, ``resource.getrusage``).
``--profile N`` first prints torch.profiler's top N ops of one step by self CPU time (the
profiled step is not among the timed ones).
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import time
from pathlib import Path

import torch
from torch.utils.flop_counter import FlopCounterMode

sys.path.insert(0, str(Path(__file__).resolve().parent))
from complexity import build  # noqa: E402


def matmul_flops_per_s(size: int = 2048, repeats: int = 10) -> float:
    a, b = torch.randn(size, size), torch.randn(size, size)
    for _ in range(2):
        a @ b
    start = time.perf_counter()
    for _ in range(repeats):
        a @ b
    return 2 * size**3 * repeats / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="epn")
    parser.add_argument("--batch", type=int, default=8)
    parser.add_argument("--points", type=int, default=512)
    parser.add_argument("--radius", type=float, default=0.2)
    parser.add_argument("--slots", type=int, default=8)
    parser.add_argument("--steps", type=int, default=5)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument(
        "--profile",
        type=int,
        default=0,
        metavar="N",
        help="print the top N ops of one step by self CPU time",
    )
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    net = build(args.config, args.radius, args.slots)
    gen = torch.Generator().manual_seed(0)
    pc1, pc2 = (torch.rand(args.batch, args.points, 3, generator=gen) for _ in range(2))

    def step() -> None:
        out = net(pc1, pc2)
        # a loss over every float output (slots2 holds indices)
        sum(v.square().mean() for v in out.values() if v.is_floating_point()).backward()

    counter = FlopCounterMode(display=False)
    with counter:
        step()
    flops = counter.get_total_flops()
    step()  # warm-up
    if args.profile:
        with torch.profiler.profile(activities=[torch.profiler.ProfilerActivity.CPU]) as prof:
            step()
        print(prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=args.profile))
    start = time.perf_counter()
    for _ in range(args.steps):
        step()
    step_s = (time.perf_counter() - start) / args.steps
    peak = matmul_flops_per_s()
    result = {
        "config": args.config,
        "batch_pairs": args.batch,
        "points": args.points,
        "step_s": step_s,
        "gflops_per_step": flops / 1e9,
        "flops_per_s": flops / step_s,
        "matmul_flops_per_s": peak,
        "ratio": flops / step_s / peak,
        "pairs_per_s": args.batch / step_s,
        "peak_mem_gib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20,
    }
    print(json.dumps(result))


if __name__ == "__main__":
    main()
