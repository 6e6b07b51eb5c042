"""Every row a study runs is an experiment (``conf/experiment/<row>.yaml``), so that
``python train.py experiment=<row>`` (``eval.py`` for a test or a classical baseline) runs
that row: a study's command composes the same config as the same command with the
experiment's choices and values given on the command line, which is how the studies wrote
their rows before (``experiment=demo model=abl_flow_both``, ``dataset=articulated
model=ours_unsup``, ``dataset=articulated model=dbscan``, pilot (a)'s ``model/net=epn
+dataset.datamodule.view_pairs=[[0,1]] ...``)."""

import pytest
from omegaconf import OmegaConf

from multibody.config import CONF_DIR, compose_run
from studies import comparison, reproduction
from studies.config import load_study
from studies.jobs import task_config

COMPARISONS = ("articulated300", "articulated300_bleed", "articulated300_ensemble",
               "articulated300_exactflow", "articulated300_nsfp", "articulated300_outliers25")

PILOT_NETS = ("pointconv", "epn_global", "epn")
#: the overrides the reproduction study gave pilot (a)'s rows before they were experiments,
#: as it wrote them: the training run's pairs (its ``pilot_a.train_overrides``) and the
#: rotated test's augmentation
OLD_VALUES = {
    **{f"articulated_pilot_a_{net}": ["+dataset.datamodule.view_pairs=[[0,1]]",
                                      "++dataset.datamodule.train_view_pairs=[[0,1]]"]
       for net in PILOT_NETS},
    **{f"articulated_pilot_a_{net}_so3": [
        "+dataset.datamodule.eval_augmentation._target_=multibody.data.common.Augmentation",
        "+dataset.datamodule.eval_augmentation.rotation=so3",
        "+dataset.datamodule.eval_augmentation.up_axis=${dataset.scale.up_axis}"]
       for net in PILOT_NETS},
}


def choices_of(experiment: str) -> list[str]:
    """A row experiment as the command line wrote it before: its defaults list as choices
    (``- override /model: x`` is ``model=x``, an experiment it builds on spelled out the same
    way), then the values it sets as the overrides of :data:`OLD_VALUES`. An experiment that
    sets other values of its own (the demo) is kept: the studies named it on the command line
    before."""
    cfg = OmegaConf.load(CONF_DIR / "experiment" / f"{experiment}.yaml")
    if set(cfg) - {"defaults"} and experiment not in OLD_VALUES:
        return [f"experiment={experiment}"]
    choices = []
    for entry in cfg.defaults:
        if isinstance(entry, str):
            choices += choices_of(entry)
        else:
            (key, value), = entry.items()
            choices.append(f"{key.removeprefix('override /')}={value}")
    # the values an experiment sets itself (one that only chooses builds on another's)
    own_values = OLD_VALUES.get(experiment, []) if set(cfg) - {"defaults"} else []
    return [*choices, *own_values]


def with_choices_spelled_out(overrides: tuple[str, ...]) -> list[str]:
    out = []
    for override in overrides:
        key, _, value = override.partition("=")
        out += choices_of(value) if key == "experiment" else [override]
    return out


def composed(kind: str, overrides, tmp_path) -> str:
    cfg = task_config(compose_run(kind, overrides, tmp_path))
    return OmegaConf.to_yaml(OmegaConf.masked_copy(cfg, [k for k in cfg if k != "paths"]))


def one_job_per_experiment(jobs):
    """The first train.py / eval.py job (seed) of each row; the seeds differ only by
    ``seed=`` (and a test's checkpoint, which is no override of the plan)."""
    seen = {}
    for job in jobs:
        if job.kind in ("train", "eval"):
            seen.setdefault((job.dataset, job.row), job)
    return list(seen.values())


def assert_rows_are_their_experiments(jobs, tmp_path):
    for job in one_job_per_experiment(jobs):
        experiments = [o for o in job.overrides if o.startswith("experiment=")]
        assert len(experiments) == 1, job.command()
        assert not any(o.partition("=")[0] in ("dataset", "model", "model/net")
                       for o in job.overrides), job.command()
        legacy = with_choices_spelled_out(job.overrides)
        assert composed(job.kind, job.overrides, tmp_path) == composed(job.kind, legacy,
                                                                       tmp_path), job.row


@pytest.mark.parametrize("name", COMPARISONS)
def test_comparison_rows_are_experiments_that_compose_as_their_old_overrides(name, tmp_path):
    cfg = load_study(name, [f"out={tmp_path / 'runs'}", f"data.root={tmp_path / 'data'}"])
    assert_rows_are_their_experiments(comparison.plan(cfg)["training"], tmp_path)


@pytest.mark.parametrize("size", ["reproduce_small", "reproduce_smoke"])
def test_reproduction_rows_are_experiments_that_compose_as_their_old_overrides(size, tmp_path):
    """Every train.py and eval.py row of every group: the learned rows, the classical
    baselines, pilot (a)'s training runs and their tests (smoke: with its tiny net's
    overrides, which the tests of a trained network repeat)."""
    cfg = load_study(size, [f"out={tmp_path / 'runs'}", "seeds=1"])
    groups = reproduction.plan(cfg)
    jobs = [j for g in groups.values() for j in g]
    assert {"train", "eval"} <= {j.kind for j in groups["pilot_a"]}
    assert {j.row for j in groups["table34"] if j.kind == "eval"} == set(cfg.baselines)
    assert_rows_are_their_experiments(jobs, tmp_path)


def test_pilot_a_experiments_set_what_the_study_config_says(tmp_path):
    """The document describes pilot (a) from the study config (its model, training pairs and
    test rotation): the experiments its rows run must set those."""
    cfg = load_study("reproduce_small", [f"out={tmp_path / 'runs'}"])
    g = cfg.pilot_a
    jobs = {j.row: j for j in reproduction.plan(cfg)["pilot_a"]}
    pairs = OmegaConf.to_container(g.train_pairs)
    for net in g.nets:
        trained = compose_run("train", jobs[f"pilot_a_{net}"].overrides, tmp_path)
        choices = trained.hydra.runtime.choices
        assert (choices.model, choices["model/net"]) == (g.model, net)
        datamodule = trained.dataset.datamodule
        assert OmegaConf.to_container(datamodule.view_pairs) == pairs
        assert OmegaConf.to_container(datamodule.train_view_pairs) == pairs
        upright = compose_run("eval", jobs[f"pilot_a_{net}_all"].overrides, tmp_path)
        assert upright.hydra.runtime.choices["model/net"] == net
        assert "view_pairs" not in upright.dataset.datamodule
        assert "eval_augmentation" not in upright.dataset.datamodule
        rotated = compose_run("eval", jobs[f"pilot_a_{net}_{g.test_rotation}"].overrides,
                              tmp_path)
        assert rotated.hydra.runtime.choices["model/net"] == net
        assert rotated.dataset.datamodule.eval_augmentation.rotation == g.test_rotation
