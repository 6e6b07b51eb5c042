"""Run the study's jobs in this process, with the same configs train.py / eval.py compose.

Each job composes ``conf/train.yaml`` or ``conf/eval.yaml`` with its overrides (as the command
:meth:`Job.command` prints would), writes Hydra's ``.hydra/`` files into its run directory,
runs the pipeline and records ``job.json`` (command, wall seconds, finish time). One process
for the whole study saves the ~10 s interpreter and import start-up of each of its dozens of
runs. A job whose ``metrics.json`` exists is skipped, so an interrupted study resumes; an
unfinished training run continues from its last checkpoint (``ckpt_path=last``, as train.py's
crash recovery: docs/reliability.md) when its folder holds a start of the same job, and any
other unfinished run directory is cleared and its job run again from the start.
"""

from __future__ import annotations

import importlib.util
import json
import logging
import shutil
import time
import traceback
from collections.abc import Callable, Sequence
from datetime import datetime, timezone
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from multibody.config import PROJECT_ROOT, compose_run
from multibody.export import resolve_checkpoint
from multibody.machine import record_machine
from multibody.reproduce.study import RESUME, Job, jobs_to_run, task_config
from multibody.training.pipeline import run_eval, run_train, write_metrics

log = logging.getLogger(__name__)

COMPLEXITY_SCRIPT = PROJECT_ROOT / "benchmarks" / "complexity.py"


def save_hydra_files(cfg: DictConfig, overrides: Sequence[str], run_dir: Path) -> None:
    """``.hydra/{config,hydra,overrides}.yaml`` as a Hydra run writes them (``multibody.report``
    reads the model / dataset names and the seed from there)."""
    folder = Path(run_dir) / ".hydra"
    folder.mkdir(parents=True, exist_ok=True)
    OmegaConf.save(task_config(cfg), folder / "config.yaml")
    OmegaConf.save(OmegaConf.create({"hydra": cfg.hydra}), folder / "hydra.yaml")
    OmegaConf.save(OmegaConf.create(list(overrides)), folder / "overrides.yaml")


def load_complexity() -> Callable[..., dict]:
    """``measure`` of ``benchmarks/complexity.py`` (a script, not part of the package)."""
    spec = importlib.util.spec_from_file_location("multibody_complexity", COMPLEXITY_SCRIPT)
    if spec is None or spec.loader is None:
        raise FileNotFoundError(f"cannot load {COMPLEXITY_SCRIPT}")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.measure


def option_values(options: Sequence[str]) -> dict[str, str]:
    """``("--points", "512", "--flag")`` -> ``{"points": "512", "flag": ""}``."""
    values: dict[str, str] = {}
    for i, token in enumerate(options):
        if token.startswith("--"):
            following = options[i + 1] if i + 1 < len(options) else "--"
            values[token[2:].replace("-", "_")] = "" if following.startswith("--") else following
    return values


def run_job(job: Job, resume: bool = False) -> str:
    """Run one job into its (fresh) run directory, or, with ``resume`` (a training job that
    :meth:`Job.resumable`), on from the last checkpoint in it; returns the command it ran."""
    if resume:
        # what the killed start may have left of an earlier finish of the job
        for name in ("job.json", "metrics.json", "pr_curve.json"):
            (job.run_dir / name).unlink(missing_ok=True)
    else:
        if job.run_dir.exists():
            shutil.rmtree(job.run_dir)
        job.run_dir.mkdir(parents=True)
    if job.kind in ("train", "eval"):
        overrides = list(job.overrides) + ([RESUME] if resume else [])
        checkpoint = None
        if job.checkpoint_of is not None:
            checkpoint = resolve_checkpoint(job.checkpoint_of, "tested")
            overrides.append(f"ckpt_path={checkpoint}")
        cfg = compose_run(job.kind, overrides, job.run_dir)
        save_hydra_files(cfg, overrides, job.run_dir)
        (run_train if job.kind == "train" else run_eval)(cfg)
        return job.command(checkpoint, resume)
    if job.kind == "motion_probe":
        from multibody.reproduce.motion_probe import main as probe

        probe([*job.options, "--out", str(job.run_dir), *job.overrides])
        return job.command()
    opts = option_values(job.options)
    record_machine(job.run_dir)
    measure = load_complexity()
    counts = measure(opts["config"], int(opts["points"]), float(opts["radius"]),
                     int(opts["slots"]))
    write_metrics({k: v for k, v in counts.items() if k != "config"}, job.run_dir)
    return job.command()


def run_jobs(jobs: Sequence[Job], printer: Callable[[str], None] = print) -> list[Job]:
    """Run every job not done yet, in order; returns the jobs that failed (their traceback is
    in ``<run_dir>/failed.txt``). A failed job does not stop the others."""
    failed = []
    todo = jobs_to_run(jobs)
    printer(f"{len(jobs) - len(todo)} of {len(jobs)} runs already done; running {len(todo)}")
    for i, job in enumerate(todo, 1):
        resume = job.resumable()
        printer(f"[{i}/{len(todo)}] {job.kind} {job.dataset} {job.row} seed {job.seed}"
                + " (resumed from its last checkpoint)" * resume)
        start = time.perf_counter()
        try:
            command = run_job(job, resume)
        except Exception:  # noqa: BLE001 -- one broken row must not lose the others
            text = traceback.format_exc()
            (job.run_dir / "failed.txt").write_text(text)
            (job.run_dir / "metrics.json").unlink(missing_ok=True)
            printer(f"  FAILED ({job.run_dir / 'failed.txt'}):\n{text}")
            failed.append(job)
            continue
        seconds = time.perf_counter() - start
        # a resumed run's seconds count from the resume
        record = {"kind": job.kind, "command": command, "plan": job.command(), "seconds": seconds,
                  "resumed": resume,
                  "finished": datetime.now(timezone.utc).isoformat(timespec="seconds")}
        (job.run_dir / "job.json").write_text(json.dumps(record, indent=2))
        printer(f"  done in {seconds:.0f} s")
    return failed
