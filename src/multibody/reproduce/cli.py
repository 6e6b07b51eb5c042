"""``python scripts/reproduce.py --size small|full [--seeds N] [--out DIR] [--doc PATH]
[--only GROUP,...] [--data-dir DIR] [--no-time-caps] [--dry-run]``

Plans the study of ``conf/reproduce/<size>.yaml``, prints the runs left and an estimate of
their time, runs them (a run finished with the same command is kept, so an interrupted
study resumes; a run of another plan is redone) and writes the document. Exit status 1 if
a run failed (the document still lists what finished, and names the failed runs).
"""

from __future__ import annotations

import argparse
import shlex
import sys
from collections.abc import Sequence
from pathlib import Path

from omegaconf import DictConfig

from multibody.reproduce.document import write_document
from multibody.reproduce.runner import run_jobs
from multibody.reproduce.study import (
    GROUPS,
    Job,
    Planner,
    jobs_to_run,
    load_study_config,
    unique_jobs,
)


def estimate_seconds(cfg: DictConfig, jobs: Sequence[Job]) -> float:
    """Expected wall seconds of the jobs not done yet, of generating each dataset none of
    whose runs is done, and of the document's figures."""
    total = float(cfg.estimate.report)
    todo = jobs_to_run(jobs)
    fresh = {job.dataset for job in jobs} - {job.dataset for job in jobs if job not in todo}
    total += sum(float(cfg.estimate.data[d]) for d in fresh if d in cfg.estimate.data)
    for job in todo:
        per_kind = cfg.estimate[job.kind]
        total += float(per_kind[job.dataset] if isinstance(per_kind, DictConfig) else per_kind)
    return total


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="scripts/reproduce.py", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--size", default="small",
                        help="conf/reproduce/<size>.yaml: small (~90 min on 2 cores), full; "
                             "smoke is the test suite's")
    parser.add_argument("--seeds", type=int, default=None,
                        help="runs per Table 2 learned row (default: the size's, 3)")
    parser.add_argument("--out", default=None, help="run folders (default logs/reproduce/<size>)")
    parser.add_argument("--doc", default="docs/results.md", help="document to write")
    parser.add_argument("--only", default=",".join(GROUPS),
                        help=f"comma-separated groups to run and write (of {', '.join(GROUPS)})")
    parser.add_argument("--data-dir", default=None,
                        help="folder of the generated datasets (default: paths.data_dir, data/)")
    parser.add_argument("--no-time-caps", action="store_true",
                        help="drop the size's wall-clock caps (trainer.max_time): every run "
                             "trains its full max_epochs, so the numbers do not depend on the "
                             "machine's speed (the time does)")
    parser.add_argument("--dry-run", action="store_true",
                        help="print the plan and the estimate, run nothing")
    return parser.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    cfg = load_study_config(args.size)
    out = Path(args.out or f"logs/reproduce/{args.size}")
    data_dir = Path(args.data_dir).resolve() if args.data_dir else None
    groups = [g.strip() for g in args.only.split(",") if g.strip()]
    plan = Planner(cfg, out, data_dir, time_caps=not args.no_time_caps).plan(groups, args.seeds)
    jobs = unique_jobs(plan)
    seeds = int(cfg.seeds if args.seeds is None else args.seeds)
    left = jobs_to_run(jobs)
    print(f"study {args.size}: {len(jobs)} runs in {', '.join(plan)}; {len(left)} left, "
          f"estimated {estimate_seconds(cfg, jobs) / 60:.0f} min on the reference 2-core CPU")
    if args.dry_run:
        for job in left:
            print(" ", job.command())
        return 0
    failed = run_jobs(jobs)
    command = shlex.join(["python", "scripts/reproduce.py", *(sys.argv[1:] if argv is None
                                                               else argv)])
    doc = write_document(cfg, plan, Path(args.doc), seeds, command)
    print(f"wrote {doc}" + (f"; {len(failed)} run(s) FAILED" if failed else ""))
    return 1 if failed else 0
