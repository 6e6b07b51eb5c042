"""The study runner: the runs of a study as :class:`Job` s, which of them are done, and running
the others, in this process one after the other or side by side as separate processes.

A job is a ``train.py`` / ``eval.py`` run with its Hydra overrides (or the pilot-(c) motion
probe, or a model-size count) and its run directory. Resume rules, shared by every study:

- a job is done when its ``metrics.json`` exists and its ``job.json`` (written by the runner
  after the run) records this job's command: a run of an older plan (other budgets, data or
  seeds) is not reported under the new command, nor is a run whose recorded config
  (``.hydra/config.yaml``) differs from what its command composes now (``conf/`` edited since);
  an evaluation of a trained network must also be newer than the training run whose checkpoint
  it tests;
- an unfinished training run continues from its last checkpoint (``ckpt_path=last``, as
  train.py's crash recovery: docs/reliability.md) when its folder holds a killed start of the
  same job; any other unfinished run directory is cleared and its job run from the start;
- a folder holding a *finished* run of another plan is cleared and redone where the study says
  ``replace_other_plans``, and refused otherwise (so that a wrong ``out`` loses no runs).

In this process (``side_by_side: 1``) each job composes ``conf/train.yaml`` / ``conf/eval.yaml``
as its command would, which saves the interpreter and import start-up of each of a study's
dozens of short runs; side by side, each job is its command in a process of one thread.
"""

from __future__ import annotations

import functools
import importlib.util
import json
import os
import shlex
import shutil
import subprocess
import sys
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import yaml
from omegaconf import DictConfig, OmegaConf

from multibody.config import PROJECT_ROOT, compose_run
from multibody.export import resolve_checkpoint
from multibody.machine import record_machine
from multibody.training.pipeline import run_eval, run_train, write_metrics
from studies.report import parse_override

#: job kinds: a train.py run, an eval.py run, the pilot (c) motion-head probe, a size count
KINDS = ("train", "eval", "motion_probe", "complexity")
#: how each kind is started from the command line (the documents print these commands)
ENTRY_POINTS = {
    "train": "python train.py",
    "eval": "python eval.py",
    "motion_probe": "python -m studies.motion_probe",
    "complexity": "python benchmarks/complexity.py",
}
#: what a training job resumed from its folder's last checkpoint adds to its overrides
RESUME = "ckpt_path=last"
#: the files a finished run's folder holds beside its checkpoints, written in this order
RESULT_FILES = ("job.json", "metrics.json", "pr_curve.json")
COMPLEXITY_SCRIPT = PROJECT_ROOT / "benchmarks" / "complexity.py"


def task_config(cfg: DictConfig) -> DictConfig:
    """A composed run config as ``.hydra/config.yaml`` holds it: all but ``hydra``."""
    return OmegaConf.masked_copy(cfg, [k for k in cfg if k != "hydra"])


@functools.cache
def composed_task(kind: str, overrides: tuple[str, ...], run_dir: Path) -> dict[str, Any]:
    """What ``.hydra/config.yaml`` of a run of ``kind`` with ``overrides`` in ``run_dir`` holds
    (unresolved), less ``ckpt_path``. Cached: a study's documents ask each job several times,
    and ``conf/`` does not change while a study runs."""
    task = task_config(compose_run(kind, overrides, run_dir))
    task.pop("ckpt_path", None)
    return OmegaConf.to_container(task, resolve=False)


def is_time_cap(override: str) -> bool:
    """Whether a Hydra override (``+``/``++`` prefixes included) sets the wall-clock cap
    ``trainer.max_time`` (``~trainer.max_time``, which deletes it, does not)."""
    key, value = parse_override(override)
    return key == "trainer.max_time" and value != "~"


def drop_time_caps(overrides: Sequence[str]) -> list[str]:
    """``overrides`` without their wall-clock caps: a run then trains its full epochs, so its
    numbers do not depend on the machine's speed."""
    return [o for o in overrides if not is_time_cap(o)]


def last_wins(overrides: Sequence[str]) -> list[str]:
    """``overrides`` without those a later one of the same key replaces (Hydra applies the
    last anyway; the printed command then shows each key once)."""
    keys = [o.split("=", 1)[0] for o in overrides]
    return [o for i, o in enumerate(overrides) if keys[i] not in keys[i + 1:]]


@dataclass(frozen=True)
class Job:
    """One run of a study.

    ``overrides``: Hydra overrides (train / eval / motion_probe). ``checkpoint_of``: for an
    eval of a trained network, the run directory whose tested checkpoint (its ``test_ckpt``)
    it evaluates (known only once that run is done). ``options``: command-line options before
    the overrides (motion_probe, complexity). ``seed`` is None for a run that draws nothing.
    """

    kind: str
    dataset: str
    row: str
    seed: int | None
    overrides: tuple[str, ...]
    run_dir: Path
    checkpoint_of: Path | None = None
    options: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"job kind must be one of {KINDS}, got {self.kind!r}")

    def arguments(self, checkpoint: str | Path | None = None, resume: bool = False) -> list[str]:
        """The command's arguments after its entry point (``checkpoint``: the resolved
        ``ckpt_path``, else a placeholder naming the run whose tested checkpoint it is;
        ``resume``: a training run continued from its folder's last checkpoint)."""
        args = list(self.overrides)
        if resume:
            args.append(RESUME)
        if self.checkpoint_of is not None:
            args.append(f"ckpt_path={checkpoint or f'<tested checkpoint of {self.checkpoint_of}>'}")
        if self.kind in ("train", "eval"):
            return [*args, f"hydra.run.dir={self.run_dir}"]
        if self.kind == "motion_probe":
            return [*self.options, "--out", str(self.run_dir), *args]
        return list(self.options)  # complexity.py prints its counts (the runner stores them)

    def command(self, checkpoint: str | Path | None = None, resume: bool = False) -> str:
        """The shell command that runs this job on its own (see :meth:`arguments`)."""
        args = self.arguments(checkpoint, resume)
        return " ".join([ENTRY_POINTS[self.kind], *(shlex.quote(a) for a in args)])

    def resumable(self) -> bool:
        """Whether the folder holds a killed start of this training job: a last checkpoint,
        no ``failed.txt`` (a run that failed is started afresh: the fix that follows a failure
        must not continue the failing run's checkpoint), and the recorded overrides (less a
        resume's ``ckpt_path=last``) and composed config of this job now. A start of another
        plan, or of configs edited since, holds another network and flow memory, so it is
        cleared and run from the start instead."""
        if (self.kind != "train" or not (self.run_dir / "checkpoints" / "last.ckpt").is_file()
                or (self.run_dir / "failed.txt").exists()):
            return False
        try:
            # unresolved: the file holds interpolations of the run's own config
            recorded = OmegaConf.to_container(
                OmegaConf.load(self.run_dir / ".hydra" / "overrides.yaml"), resolve=False)
        except (OSError, yaml.YAMLError):  # missing, or a write that the kill cut short
            return False
        if [str(o) for o in recorded if str(o) != RESUME] != list(self.overrides):
            return False
        return self.config_is_current()

    def config_is_current(self) -> bool:
        """Whether the folder's ``.hydra/config.yaml`` (what the run ran) is the config this
        job composes now, ``ckpt_path`` aside: the same command after an edit of ``conf/``
        (a new default) is another run. Kinds without a Hydra config always are."""
        if self.kind not in ("train", "eval"):
            return True
        try:
            recorded = OmegaConf.load(self.run_dir / ".hydra" / "config.yaml")
        except (OSError, yaml.YAMLError):  # missing, or a write that a kill cut short
            return False
        recorded.pop("ckpt_path", None)
        return (composed_task(self.kind, self.overrides, self.run_dir)
                == OmegaConf.to_container(recorded, resolve=False))

    def finished(self) -> bool:
        """Whether the folder holds a finished run (of any plan)."""
        return (self.run_dir / "metrics.json").is_file()

    def of_this_plan(self) -> bool:
        """Whether the folder's ``job.json`` records this job's command."""
        return read_job_record(self.run_dir).get("plan") == self.command()

    def is_done(self) -> bool:
        """Finished as planned now (module docstring)."""
        if not (self.finished() and self.of_this_plan() and self.config_is_current()):
            return False
        if self.checkpoint_of is None:
            return True
        trained = read_job_record(self.checkpoint_of).get("finished")
        return trained is not None and trained <= read_job_record(self.run_dir).get("finished", "")


def read_job_record(run_dir: Path) -> dict[str, Any]:
    """``job.json`` of a finished run (empty if absent, e.g. an interrupted write)."""
    path = Path(run_dir) / "job.json"
    return json.loads(path.read_text()) if path.is_file() else {}


def unique_jobs(groups: dict[str, list[Job]]) -> list[Job]:
    """Every job once (a run shared by two groups keeps its first place), dependencies first:
    an eval of a trained network comes after every training run."""
    seen: dict[Path, Job] = {}
    for jobs in groups.values():
        for job in jobs:
            seen.setdefault(job.run_dir, job)
    return sorted(seen.values(), key=lambda j: j.checkpoint_of is not None)


def jobs_to_run(jobs: Sequence[Job]) -> list[Job]:
    """The jobs a study run has to (re)do, in order: those not done, and the evaluations of a
    checkpoint that one of those will retrain. ``Job.is_done`` alone cannot see the second
    kind before the training run is redone: until then the old evaluation is newer than the
    old training run, and it would be kept while its checkpoint is replaced. Training jobs
    come before their evaluations in a plan."""
    todo: list[Job] = []
    redone: set[Path] = set()
    for job in jobs:
        if not job.is_done() or job.checkpoint_of in redone:
            todo.append(job)
            redone.add(job.run_dir)
    return todo


def estimate_seconds(cfg: DictConfig, jobs: Sequence[Job]) -> float:
    """Expected wall seconds of the jobs not done yet, of generating each dataset none of
    whose runs is done, and of the document, from the config's ``estimate`` (seconds per job
    kind, or per kind and dataset)."""
    total = float(cfg.estimate.report)
    todo = jobs_to_run(jobs)
    fresh = {job.dataset for job in jobs} - {job.dataset for job in jobs if job not in todo}
    total += sum(float(cfg.estimate.data[d]) for d in fresh if d in cfg.estimate.data)
    for job in todo:
        per_kind = cfg.estimate[job.kind]
        total += float(per_kind[job.dataset] if isinstance(per_kind, DictConfig) else per_kind)
    return total


def killed_start_of_another_plan(job: Job) -> bool:
    """A training folder left with a last checkpoint, no result and no failure, that is not a
    start of this job (:meth:`Job.resumable`)."""
    return (job.kind == "train" and not job.finished()
            and (job.run_dir / "checkpoints" / "last.ckpt").is_file()
            and not (job.run_dir / "failed.txt").exists() and not job.resumable())


def refuse_other_plans(jobs: Sequence[Job]) -> None:
    """Raise before anything runs when a job's folder holds a finished run of another plan, or
    a killed training start of another plan (its checkpoint holds its own data's flow memory,
    so it is neither resumed as this job's nor cleared)."""
    others = [str(j.run_dir) for j in jobs
              if (j.finished() and not j.of_this_plan()) or killed_start_of_another_plan(j)]
    if others:
        raise ValueError("runs of another plan (other overrides, or not run by this runner) "
                         "in " + ", ".join(others) + "; remove them, choose another "
                         "out, or set replace_other_plans=true")


def prepare_run_dir(job: Job, resume: bool) -> None:
    """A fresh run directory, or, resuming, the killed start's without what it may have left
    of an earlier finish of the job."""
    if resume:
        for name in RESULT_FILES:
            (job.run_dir / name).unlink(missing_ok=True)
        return
    if job.run_dir.exists():
        shutil.rmtree(job.run_dir)
    job.run_dir.mkdir(parents=True)


def save_hydra_files(cfg: DictConfig, overrides: Sequence[str], run_dir: Path) -> None:
    """``.hydra/{config,hydra,overrides}.yaml`` as a Hydra run writes them (``studies.report``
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


def tested_checkpoint(job: Job) -> Path | None:
    """The checkpoint an eval of a trained network tests (None for other jobs)."""
    return None if job.checkpoint_of is None else resolve_checkpoint(job.checkpoint_of, "tested")


def run_in_process(job: Job, resume: bool) -> None:
    """Run one job in this process into its prepared run directory."""
    if job.kind in ("train", "eval"):
        overrides = list(job.overrides) + ([RESUME] if resume else [])
        checkpoint = tested_checkpoint(job)
        if checkpoint is not None:
            overrides.append(f"ckpt_path={checkpoint}")
        cfg = compose_run(job.kind, overrides, job.run_dir)
        save_hydra_files(cfg, overrides, job.run_dir)
        (run_train if job.kind == "train" else run_eval)(cfg)
    elif job.kind == "motion_probe":
        from studies.motion_probe import main as probe

        probe(job.arguments())
    else:
        opts = option_values(job.options)
        record_machine(job.run_dir)
        counts = load_complexity()(opts["config"], int(opts["points"]), float(opts["radius"]),
                                   int(opts["slots"]))
        write_metrics({k: v for k, v in counts.items() if k != "config"}, job.run_dir)


def process_command(job: Job, resume: bool) -> list[str]:
    """The job's command as a process of this interpreter (train / eval jobs only)."""
    if job.kind not in ("train", "eval"):
        raise ValueError(f"only train and eval jobs run side by side, not {job.kind}")
    script = PROJECT_ROOT / ENTRY_POINTS[job.kind].split()[-1]
    return [sys.executable, str(script), *job.arguments(tested_checkpoint(job), resume)]


def record_finish(job: Job, resume: bool, seconds: float) -> None:
    """``job.json``: the command run and the plan's, wall seconds (a resumed run's count from
    the resume) and finish time."""
    record = {"kind": job.kind, "command": job.command(tested_checkpoint(job), resume),
              "plan": job.command(), "seconds": seconds, "resumed": resume,
              "finished": datetime.now(timezone.utc).isoformat(timespec="seconds")}
    (job.run_dir / "job.json").write_text(json.dumps(record, indent=2))


def record_failure(job: Job, text: str) -> None:
    (job.run_dir / "failed.txt").write_text(text)
    (job.run_dir / "metrics.json").unlink(missing_ok=True)


def describe(job: Job, resume: bool) -> str:
    return (f"{job.kind} {job.dataset} {job.row} seed {job.seed}"
            + " (resumed from its last checkpoint)" * resume)


def run_jobs(jobs: Sequence[Job], side_by_side: int = 1, replace_other_plans: bool = True,
             skip_training: bool = False, printer: Callable[[str], None] = print) -> list[Job]:
    """Run every job not done yet (module docstring); returns the jobs that failed (their
    traceback or exit status is in ``<run_dir>/failed.txt``). A failed job does not stop the
    others. ``skip_training``: start no training run (nor an eval of a training not done)."""
    if side_by_side < 1:
        raise ValueError(f"side_by_side must be at least 1, got {side_by_side}")
    if not replace_other_plans:
        refuse_other_plans(jobs)
    left = todo = jobs_to_run(jobs)
    if skip_training:
        todo = [j for j in todo if j.kind != "train"
                and (j.checkpoint_of is None or j.checkpoint_of not in {t.run_dir for t in todo})]
    printer(f"{len(jobs) - len(left)} of {len(jobs)} runs already done; "
            f"running {len(todo)}" + (f", {side_by_side} side by side" if side_by_side > 1 else ""))
    if side_by_side == 1:
        return [job for i, job in enumerate(todo, 1)
                if not run_one_in_process(job, f"[{i}/{len(todo)}]", printer)]
    return run_side_by_side(todo, side_by_side, printer)


def run_one_in_process(job: Job, position: str, printer: Callable[[str], None]) -> bool:
    """Run ``job`` in this process; whether it finished."""
    resume = job.resumable()
    printer(f"{position} {describe(job, resume)}")
    start = time.perf_counter()
    try:
        prepare_run_dir(job, resume)
        run_in_process(job, resume)
    except Exception:  # noqa: BLE001 -- one broken row must not lose the others
        text = traceback.format_exc()
        record_failure(job, text)
        printer(f"  FAILED ({job.run_dir / 'failed.txt'}):\n{text}")
        return False
    seconds = time.perf_counter() - start
    record_finish(job, resume, seconds)
    printer(f"  done in {seconds:.0f} s")
    return True


def run_side_by_side(jobs: Sequence[Job], at_once: int,
                     printer: Callable[[str], None]) -> list[Job]:
    """Run ``jobs`` as processes of one thread each, ``at_once`` at a time in order; an eval of
    a trained network starts once that training run has finished (and not if it failed).
    Each run's output goes to ``<run_dir>/job.log``, appended to, so that a resumed run's log
    keeps why its first start stopped."""
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    waiting, running, failed = list(jobs), [], []
    failed_dirs: set[Path] = set()
    while waiting or running:
        pending_dirs = {j.run_dir for j in waiting} | {j.run_dir for j, *_ in running}
        for job in [j for j in waiting if j.checkpoint_of in failed_dirs]:
            waiting.remove(job)
            failed.append(job)
            printer(f"  skipped {describe(job, False)}: its training run failed")
        ready = [j for j in waiting if j.checkpoint_of not in pending_dirs]
        for job in ready[:at_once - len(running)]:
            waiting.remove(job)
            resume = job.resumable()
            prepare_run_dir(job, resume)
            printer(f"  start {describe(job, resume)}")
            with (job.run_dir / "job.log").open("a") as log:
                process = subprocess.Popen(process_command(job, resume), cwd=PROJECT_ROOT,
                                           env=env, stdout=log, stderr=subprocess.STDOUT)
            running.append((job, process, resume, time.perf_counter()))
        time.sleep(0.2)
        for entry in [e for e in running if e[1].poll() is not None]:
            running.remove(entry)
            job, process, resume, start = entry
            if process.returncode == 0 and job.finished():
                record_finish(job, resume, time.perf_counter() - start)
                printer(f"  done {describe(job, resume)}")
                continue
            record_failure(job, f"exit status {process.returncode}; see {job.run_dir}/job.log\n")
            failed.append(job)
            failed_dirs.add(job.run_dir)
            printer(f"  FAILED {describe(job, resume)} ({job.run_dir / 'job.log'})")
    return failed


@contextmanager
def study_lock(out: Path) -> Iterator[None]:
    """Hold ``out/study.lock`` while a study runs into ``out``: two studies may share run
    folders (a variant that retests another's runs), and two studies training into one folder
    would corrupt it. A lock whose process is gone (a killed study) is taken over."""
    out.mkdir(parents=True, exist_ok=True)
    lock = out / "study.lock"
    while True:
        try:
            handle = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            break
        except FileExistsError:
            holder = lock.read_text().strip()
            if holder.isdigit() and Path(f"/proc/{holder}").exists():
                raise RuntimeError(f"{lock}: the study of process {holder} is running into "
                                   f"{out}; wait for it to end") from None
            lock.unlink(missing_ok=True)
    os.write(handle, str(os.getpid()).encode())
    os.close(handle)
    try:
        yield
    finally:
        lock.unlink(missing_ok=True)
