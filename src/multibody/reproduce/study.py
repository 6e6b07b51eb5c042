"""The plan of the reproduction study: which runs each table needs, with their Hydra overrides.

A study config is ``conf/reproduce/base.yaml`` with a size file (``small``, ``full``, ``smoke``)
merged on top (:func:`load_study_config`). :func:`plan` turns it into one list of
:class:`Job` per group; a run shared by two tables (the full model of Table 2 is row 6 of
Table 1) is one job with one run directory, ``<out>/<dataset>/<row>/seed<seed>``.
"""

from __future__ import annotations

import json
import shlex
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from omegaconf import DictConfig, ListConfig, OmegaConf

from multibody import config
from multibody.report import parse_override

CONF_DIR = config.CONF_DIR / "reproduce"
#: the study's groups, in the order the document shows them
GROUPS = ("table2", "table1", "table34", "pilot_a", "pilot_c", "sensitivity", "complexity")
#: job kinds: a train.py run, an eval.py run, the pilot (c) motion-head probe, a size count
KINDS = ("train", "eval", "motion_probe", "complexity")
#: how each kind is started from the command line (the document prints these commands)
ENTRY_POINTS = {
    "train": "python train.py",
    "eval": "python eval.py",
    "motion_probe": "python -m multibody.reproduce.motion_probe",
    "complexity": "python benchmarks/complexity.py",
}
#: what a training job resumed from its folder's last checkpoint adds to its overrides
RESUME = "ckpt_path=last"


def task_config(cfg: DictConfig) -> DictConfig:
    """A composed run config as ``.hydra/config.yaml`` holds it: all but ``hydra``."""
    return OmegaConf.masked_copy(cfg, [k for k in cfg if k != "hydra"])


@dataclass(frozen=True)
class Job:
    """One run of the study.

    ``overrides``: Hydra overrides (train / eval / motion_probe) or command-line options
    (complexity). ``checkpoint_of``: for an eval of a trained network, the run directory
    whose tested checkpoint (its ``test_ckpt``) it evaluates (known only once that run is done).
    """

    kind: str
    dataset: str
    row: str
    seed: int
    overrides: tuple[str, ...]
    run_dir: Path
    checkpoint_of: Path | None = None
    options: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"job kind must be one of {KINDS}, got {self.kind!r}")

    def command(self, checkpoint: str | Path | None = None, resume: bool = False) -> str:
        """The shell command that runs this job on its own (``checkpoint``: the resolved
        ``ckpt_path``, else a placeholder naming the run whose tested checkpoint it is;
        ``resume``: a training run continued from its folder's last checkpoint)."""
        args = list(self.overrides)
        if resume:
            args.append(RESUME)
        if self.checkpoint_of is not None:
            args.append(f"ckpt_path={checkpoint or f'<tested checkpoint of {self.checkpoint_of}>'}")
        if self.kind in ("train", "eval"):
            args.append(f"hydra.run.dir={self.run_dir}")
        elif self.kind == "motion_probe":
            args = [*self.options, "--out", str(self.run_dir), *args]
        else:  # complexity.py prints its counts (the study stores them in run_dir)
            args = list(self.options)
        return " ".join([ENTRY_POINTS[self.kind], *(shlex.quote(a) for a in args)])

    def resumable(self) -> bool:
        """Whether the folder holds a killed start of this training job: a last checkpoint,
        no ``failed.txt`` (a run that raised is started afresh: the fix that follows a
        failure must not continue the failing run's checkpoint), and the recorded overrides
        (less a resume's ``ckpt_path=last``) and composed config of this job now. A start of
        another plan, or of configs edited since, holds another network and flow memory, so
        it is cleared and run from the start instead."""
        folder = self.run_dir / ".hydra"
        if (self.kind != "train" or not (self.run_dir / "checkpoints" / "last.ckpt").is_file()
                or (self.run_dir / "failed.txt").exists()):
            return False
        try:
            # unresolved: the files hold interpolations of the run's own config
            recorded = OmegaConf.to_container(OmegaConf.load(folder / "overrides.yaml"),
                                              resolve=False)
            recorded_config = OmegaConf.load(folder / "config.yaml")
        except (OSError, yaml.YAMLError):  # missing, or a write that the kill cut short
            return False
        if [str(o) for o in recorded if str(o) != RESUME] != list(self.overrides):
            return False
        task = task_config(config.compose_run(self.kind, self.overrides, self.run_dir))
        for composed in (task, recorded_config):
            composed.pop("ckpt_path", None)
        return (OmegaConf.to_container(task, resolve=False)
                == OmegaConf.to_container(recorded_config, resolve=False))

    def is_done(self) -> bool:
        """Finished as planned now: ``metrics.json`` exists (written last, atomically) and
        ``job.json`` records this job's command, so a run of an older plan (other budgets,
        data or seeds) is redone instead of reported under the new command; an evaluation
        must also be newer than the training run whose checkpoint it tests."""
        if not (self.run_dir / "metrics.json").is_file():
            return False
        record = read_job_record(self.run_dir)
        if record.get("plan") != self.command():
            return False
        if self.checkpoint_of is None:
            return True
        trained = read_job_record(self.checkpoint_of).get("finished")
        return trained is not None and trained <= record.get("finished", "")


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


def read_job_record(run_dir: Path) -> dict[str, Any]:
    """``job.json`` of a finished run (empty if absent, e.g. an interrupted write)."""
    path = Path(run_dir) / "job.json"
    return json.loads(path.read_text()) if path.is_file() else {}


def load_study_config(size: str, conf_dir: Path = CONF_DIR) -> DictConfig:
    """``base.yaml`` with ``<size>.yaml`` merged on top; names the sizes there are if absent."""
    path = conf_dir / f"{size}.yaml"
    if not path.is_file():
        sizes = sorted(p.stem for p in conf_dir.glob("*.yaml") if p.stem != "base")
        raise FileNotFoundError(f"no study size {size!r} ({path}); sizes: {', '.join(sizes)}")
    return OmegaConf.merge(OmegaConf.load(conf_dir / "base.yaml"), OmegaConf.load(path))


def raw(overrides: Sequence[str]) -> list[str]:
    """A list of Hydra overrides as written: their ``${...}`` are for the run's config, not
    for the study config that holds them."""
    if isinstance(overrides, ListConfig):
        return [str(v) for v in OmegaConf.to_container(overrides, resolve=False)]
    return [str(v) for v in overrides]


def last_wins(overrides: Sequence[str]) -> list[str]:
    """``overrides`` without those a later one of the same key replaces (Hydra applies the
    last anyway; the printed command then shows each key once)."""
    keys = [o.split("=", 1)[0] for o in overrides]
    return [o for i, o in enumerate(overrides) if keys[i] not in keys[i + 1:]]


def seeds_of(cfg: DictConfig, count: int) -> list[int]:
    """The ``count`` training seeds of a row: ``seed``, ``seed + 1``, ..."""
    return [int(cfg.seed) + k for k in range(count)]


def is_time_cap(override: str) -> bool:
    """Whether a Hydra override (``+``/``++`` prefixes included) sets the wall-clock cap
    ``trainer.max_time`` (``~trainer.max_time``, which deletes it, does not)."""
    key, value = parse_override(override)
    return key == "trainer.max_time" and value != "~"


class Planner:
    """Builds the jobs of each group from a study config, with run directories under ``out``.

    ``time_caps=False`` drops the size's wall-clock caps (``trainer.max_time``): every run then
    trains its full ``max_epochs``, so the numbers do not depend on the machine's speed.
    """

    def __init__(self, cfg: DictConfig, out: Path, data_dir: Path | None = None,
                 time_caps: bool = True) -> None:
        self.cfg = cfg
        self.out = Path(out)
        self.data_dir = data_dir
        self.time_caps = time_caps

    def base(self, dataset: str) -> list[str]:
        """Overrides every run on ``dataset`` gets: quiet output, the size's data settings."""
        ov = self.cfg.overrides
        extra = [f"paths.data_dir={self.data_dir}"] if self.data_dir is not None else []
        return [*raw(ov.common), *raw(ov.size), *extra, f"dataset={dataset}",
                *raw(ov.datasets.get(dataset, []))]

    def run_dir(self, dataset: str, row: str, seed: int) -> Path:
        return self.out / dataset / row / f"seed{seed}"

    def train(self, dataset: str, row: str, seed: int, model_overrides: Sequence[str],
              budget: Sequence[str] = ()) -> Job:
        """Training budget: the size's ``overrides.train``, then (winning over it) the
        dataset's ``overrides.train_datasets`` entry, then a group's own ``budget``."""
        ov = self.cfg.overrides
        overrides = last_wins([*self.base(dataset), *model_overrides, *raw(ov.net),
                               *raw(ov.train_common), *raw(ov.train),
                               *raw(ov.train_datasets.get(dataset, [])), *raw(budget),
                               f"seed={seed}"])
        if not self.time_caps:
            overrides = [o for o in overrides if not is_time_cap(o)]
        return Job("train", dataset, row, seed, tuple(overrides), self.run_dir(dataset, row, seed))

    def baseline(self, dataset: str, model: str) -> Job:
        seed = int(self.cfg.seed)
        overrides = [*self.base(dataset), f"model={model}", f"seed={seed}"]
        return Job("eval", dataset, model, seed, tuple(overrides),
                   self.run_dir(dataset, model, seed))

    def trained_rows(self, dataset: str, rows: Iterable[str], seeds: int,
                     configs: Mapping[str, str] | None = None) -> list[Job]:
        """``seeds`` training runs of each row, with the model config of its name or, for a
        row in ``configs`` (row -> model config), that one."""
        configs = configs or {}
        return [self.train(dataset, r, s, [f"model={configs.get(r, r)}"])
                for r in rows for s in seeds_of(self.cfg, seeds)]

    # ---------------------------------------------------------------------------- groups
    def table2(self, seeds: int) -> list[Job]:
        g = self.cfg.table2
        return [*self.trained_rows(g.dataset, g.models, seeds, g.get("configs")),
                *(self.baseline(g.dataset, b) for b in self.cfg.baselines)]

    def table1(self) -> list[Job]:
        g = self.cfg.table1
        return self.trained_rows(g.dataset, [r.model for r in g.rows], self.cfg.other_seeds)

    def table34(self) -> list[Job]:
        g = self.cfg.table34
        return [job for d in g.datasets
                for job in [*self.trained_rows(d, g.models, self.cfg.other_seeds),
                            *(self.baseline(d, b) for b in self.cfg.baselines)]]

    def pilot_a(self) -> list[Job]:
        """Per net: train on the first frames (its own test: first frames), then eval.py on
        all frames and on all frames under a random rotation of each test pair."""
        g = self.cfg.pilot_a
        rotation = [
            "+dataset.datamodule.eval_augmentation._target_=multibody.data.common.Augmentation",
            f"+dataset.datamodule.eval_augmentation.rotation={g.test_rotation}",
            "+dataset.datamodule.eval_augmentation.up_axis=${dataset.scale.up_axis}",
        ]
        jobs = []
        for net in g.nets:
            model = [f"model={g.model}", f"model/net={net}", *raw(self.cfg.overrides.net)]
            for seed in seeds_of(self.cfg, self.cfg.other_seeds):
                trained = self.train(g.dataset, f"pilot_a_{net}", seed,
                                     [*model, *raw(g.train_overrides)], g.budget)
                jobs.append(trained)
                for variant, extra in (("all", []), (g.test_rotation, rotation)):
                    row = f"pilot_a_{net}_{variant}"
                    overrides = [*self.base(g.dataset), *model, *extra]
                    jobs.append(Job("eval", g.dataset, row, seed, tuple(overrides),
                                    self.run_dir(g.dataset, row, seed), trained.run_dir))
        return jobs

    def pilot_c(self) -> list[Job]:
        g = self.cfg.pilot_c
        options = ("--steps", str(g.steps), "--batch-size", str(g.batch_size), "--lr", str(g.lr))
        options += ("--train-backbone",) if g.train_backbone else ()
        options += ("--eval-pairs", str(g.eval_pairs)) if g.eval_pairs is not None else ()
        jobs = []
        for net in g.nets:
            for seed in seeds_of(self.cfg, self.cfg.other_seeds):
                row = f"pilot_c_{net}"
                overrides = [*self.base(g.dataset), f"model/net={net}",
                             *raw(self.cfg.overrides.net), f"seed={seed}"]
                jobs.append(Job("motion_probe", g.dataset, row, seed, tuple(overrides),
                                self.run_dir(g.dataset, row, seed), options=options))
        return jobs

    def sensitivity(self) -> list[Job]:
        g = self.cfg.sensitivity
        return [
            self.train(g.dataset, sensitivity_row(a, t), s,
                       [f"model={g.model}", f"model.alpha={a}", f"model.tau={hydra_value(t)}"])
            for a in g.alpha for t in g.tau for s in seeds_of(self.cfg, self.cfg.other_seeds)
        ]

    def complexity(self) -> list[Job]:
        g = self.cfg.complexity
        options = ("--points", str(g.points), "--radius", str(g.radius), "--slots", str(g.slots))
        return [Job("complexity", "none", net, 0, (), self.out / "complexity" / net,
                    options=("--config", net, *options)) for net in g.nets]

    def plan(self, groups: Sequence[str], seeds: int | None = None) -> dict[str, list[Job]]:
        """The jobs of each group in ``groups`` (``seeds``: runs per Table 2 learned row)."""
        unknown = sorted(set(groups) - set(GROUPS))
        if unknown:
            raise ValueError(f"unknown study group(s) {unknown}; groups: {', '.join(GROUPS)}")
        seeds = int(self.cfg.seeds if seeds is None else seeds)
        if seeds < 1:
            raise ValueError(f"--seeds must be >= 1, got {seeds}")
        build = {"table2": lambda: self.table2(seeds), "table1": self.table1,
                 "table34": self.table34, "pilot_a": self.pilot_a, "pilot_c": self.pilot_c,
                 "sensitivity": self.sensitivity, "complexity": self.complexity}
        return {g: build[g]() for g in GROUPS if g in groups}


def hydra_value(value: object) -> str:
    """A plain value as a Hydra override writes it (None is ``null``)."""
    return "null" if value is None else str(value)


def sensitivity_row(alpha: float, tau: float | None) -> str:
    """Row (and run folder) name of one alpha x tau grid cell."""
    return f"sens_alpha{alpha}_tau{tau}"


def unique_jobs(groups: dict[str, list[Job]]) -> list[Job]:
    """Every job once (a run shared by two groups keeps its first place), dependencies first:
    an eval of a trained network comes after that network's training run."""
    seen: dict[Path, Job] = {}
    for jobs in groups.values():
        for job in jobs:
            seen.setdefault(job.run_dir, job)
    return sorted(seen.values(), key=lambda j: j.checkpoint_of is not None)
