"""The reproduction study: every table, ablation and pilot study of the paper on generated
data (``conf/study/reproduce_<size>.yaml`` -> ``docs/results.md``).

:class:`Planner` turns the study config into one list of :class:`~studies.jobs.Job` per group;
a run shared by two tables (the full model of Table 2 is row 6 of Table 1) is one job with one
run directory, ``<out>/<dataset>/<row>/seed<seed>``. The document is
:mod:`studies.reproduction_document`'s.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

from omegaconf import DictConfig, ListConfig, OmegaConf

from studies.jobs import Job, drop_time_caps, last_wins

#: the study's groups, in the order the document shows them
GROUPS = ("table2", "table1", "table34", "pilot_a", "pilot_c", "sensitivity", "complexity")


def raw(overrides: Sequence[str]) -> list[str]:
    """A list of Hydra overrides as written: their ``${...}`` are for the run's config, not
    for the study config that holds them."""
    if isinstance(overrides, ListConfig):
        return [str(v) for v in OmegaConf.to_container(overrides, resolve=False)]
    return [str(v) for v in overrides]


def seeds_of(cfg: DictConfig, count: int) -> list[int]:
    """The ``count`` training seeds of a row: ``seed``, ``seed + 1``, ..."""
    return [int(cfg.seed) + k for k in range(count)]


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

    def base(self, dataset: str, experiment: str | None = None) -> list[str]:
        """Overrides every run on ``dataset`` gets: quiet output, the size's data settings,
        and the run's config choice: ``experiment`` (which names its dataset) or else the
        dataset."""
        ov = self.cfg.overrides
        extra = [f"paths.data_dir={self.data_dir}"] if self.data_dir is not None else []
        choice = f"experiment={experiment}" if experiment else f"dataset={dataset}"
        return [*raw(ov.common), *raw(ov.size), *extra, choice,
                *raw(ov.datasets.get(dataset, []))]

    def run_dir(self, dataset: str, row: str, seed: int) -> Path:
        return self.out / dataset / row / f"seed{seed}"

    def train(self, dataset: str, row: str, seed: int, model_overrides: Sequence[str],
              budget: Sequence[str] = (), experiment: str | None = None) -> Job:
        """Training budget: the size's ``overrides.train``, then (winning over it) the
        dataset's ``overrides.train_datasets`` entry, then a group's own ``budget``."""
        ov = self.cfg.overrides
        overrides = last_wins([*self.base(dataset, experiment), *model_overrides, *raw(ov.net),
                               *raw(ov.train_common), *raw(ov.train),
                               *raw(ov.train_datasets.get(dataset, [])), *raw(budget),
                               f"seed={seed}"])
        if not self.time_caps:
            overrides = drop_time_caps(overrides)
        return Job("train", dataset, row, seed, tuple(overrides), self.run_dir(dataset, row, seed))

    def baseline(self, dataset: str, model: str) -> Job:
        """A classical baseline's eval.py run: the experiment of ``dataset`` and ``model``
        (:func:`row_experiment`); training-free, so one run at the study's seed."""
        seed = int(self.cfg.seed)
        overrides = [*self.base(dataset, row_experiment(dataset, model)), f"seed={seed}"]
        return Job("eval", dataset, model, seed, tuple(overrides),
                   self.run_dir(dataset, model, seed))

    def trained_rows(self, dataset: str, rows: Iterable[str], seeds: int,
                     configs: Mapping[str, str] | None = None) -> list[Job]:
        """``seeds`` training runs of each row: the experiment of ``dataset`` and the model
        config of the row's name or, for a row in ``configs`` (row -> model config), that
        one (:func:`row_experiment`)."""
        configs = configs or {}
        return [self.train(dataset, r, s, [],
                           experiment=row_experiment(dataset, configs.get(r, r)))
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
        all frames and on all frames under a random rotation of each test pair. Each of the
        three is the experiment of its row (:func:`row_experiment`): the model, the net, the
        training pairs and the test's rotation are in the experiments, the size's data and
        budget here."""
        g = self.cfg.pilot_a
        net_overrides = raw(self.cfg.overrides.net)
        jobs = []
        for net in g.nets:
            row = f"pilot_a_{net}"
            for seed in seeds_of(self.cfg, self.cfg.other_seeds):
                trained = self.train(g.dataset, row, seed, [], g.budget,
                                     experiment=row_experiment(g.dataset, row))
                jobs.append(trained)
                for variant in ("all", g.test_rotation):
                    test = f"{row}_{variant}"
                    # the trained network's size (smoke's tiny net), so its checkpoint loads
                    overrides = [*self.base(g.dataset, row_experiment(g.dataset, test)),
                                 *net_overrides]
                    jobs.append(Job("eval", g.dataset, test, seed, tuple(overrides),
                                    self.run_dir(g.dataset, test, seed), trained.run_dir))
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
                       [f"model.alpha={a}", f"model.tau={hydra_value(t)}"],
                       experiment=row_experiment(g.dataset, g.model))
            for a in g.alpha for t in g.tau for s in seeds_of(self.cfg, self.cfg.other_seeds)
        ]

    def complexity(self) -> list[Job]:
        g = self.cfg.complexity
        options = ("--points", str(g.points), "--radius", str(g.radius), "--slots", str(g.slots))
        return [Job("complexity", "none", net, 0, (), self.out / "complexity" / net,
                    options=("--config", net, *options)) for net in g.nets]

    def plan(self, groups: Sequence[str]) -> dict[str, list[Job]]:
        """The jobs of each group in ``groups`` (``seeds`` of the config: runs per Table 2
        learned row)."""
        unknown = sorted(set(groups) - set(GROUPS))
        if unknown:
            raise ValueError(f"unknown study group(s) {unknown}; groups: {', '.join(GROUPS)}")
        seeds = int(self.cfg.seeds)
        if seeds < 1:
            raise ValueError(f"seeds must be >= 1, got {seeds}")
        build = {"table2": lambda: self.table2(seeds), "table1": self.table1,
                 "table34": self.table34, "pilot_a": self.pilot_a, "pilot_c": self.pilot_c,
                 "sensitivity": self.sensitivity, "complexity": self.complexity}
        return {g: build[g]() for g in GROUPS if g in groups}


def row_experiment(dataset: str, row: str) -> str:
    """The experiment of a study row, ``conf/experiment/<dataset>_<row>.yaml``: a learned
    row's dataset and model config (``row`` is its model config's name, or a pilot's row), a
    classical baseline's dataset and model, so that ``python train.py experiment=<it>`` (or
    ``eval.py``) is the row; the study adds its size's data and budget."""
    return f"{dataset}_{row}"


def hydra_value(value: object) -> str:
    """A plain value as a Hydra override writes it (None is ``null``)."""
    return "null" if value is None else str(value)


def sensitivity_row(alpha: float, tau: float | None) -> str:
    """Row (and run folder) name of one alpha x tau grid cell."""
    return f"sens_alpha{alpha}_tau{tau}"



def plan(cfg: DictConfig) -> dict[str, list[Job]]:
    """The jobs of the study config's ``groups``, under its ``out``."""
    data_dir = Path(cfg.data_dir).resolve() if cfg.data_dir else None
    planner = Planner(cfg, Path(cfg.out), data_dir, time_caps=cfg.time_caps)
    return planner.plan([str(g) for g in cfg.groups])

