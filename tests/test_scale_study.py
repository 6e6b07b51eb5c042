"""scripts/scale_study.py: the 300-scene comparison's commands, resume and document."""

from __future__ import annotations

import json
import shutil
import subprocess

import numpy as np
import pytest

import multibody.machine as machines
from tests.helpers import ROOT, load_script

SCORES = {"PQ": 0.4, "F1": 0.5, "Pre": 0.6, "Rec": 0.5, "mIoU": 0.4, "RI": 0.7}


def fake_data(root, scenes=300):
    (root / "mbs-sapien").mkdir(parents=True)
    ids = list(range(scenes))
    meta = {"train": ids[: scenes * 7 // 10], "val": ids[scenes * 7 // 10: scenes * 8 // 10],
            "test": ids[scenes * 8 // 10:]}
    (root / "mbs-sapien" / "meta.json").write_text(json.dumps(meta))


def fake_run(run_dir, ap, epoch=5, overrides=None, val=()):
    """A finished run: metrics.json, and a CSV log of the validation AP per epoch ``val``."""
    run_dir.mkdir(parents=True)
    log = run_dir / "csv" / "version_0"
    log.mkdir(parents=True)
    (log / "metrics.csv").write_text("epoch,val/AP,train/loss_epoch\n" + "".join(
        f"{e},{v},\n{e},,1.0\n" for e, v in enumerate(val)))
    if overrides is not None:
        (run_dir / ".hydra").mkdir()
        (run_dir / ".hydra" / "overrides.yaml").write_text("".join(f"- {o}\n" for o in overrides))
    metrics = {"AP": ap, **SCORES, "tested_epoch": epoch, "train_seconds": 1800.0,
               "time_limit_reached": 0.0}
    (run_dir / "metrics.json").write_text(json.dumps(metrics))


def test_dry_run_prints_each_seeds_pair_and_the_baseline(tmp_path):
    script = load_script("scale_study")
    text = script.main(["--dry-run", "--root", str(tmp_path / "data"), "--out",
                        str(tmp_path / "runs"), "--seeds", "3", "4"])
    lines = text.splitlines()
    assert len(lines) == 1 + 4 + 1  # generation, two rows x two seeds, DBSCAN
    assert "multibody.data.generate articulated" in lines[0] and "--scenes 300" in lines[0]
    abl = [line for line in lines if "model=abl_flow_both" in line]
    assert len(abl) == 2 and all("experiment=demo" in line for line in abl)
    assert "seed=4" in abl[1] and abl[1].endswith(f"hydra.run.dir={tmp_path / 'runs' / 'abl_s4'}")
    assert "eval.py dataset=articulated model=dbscan" in lines[-1]


def test_finished_runs_are_kept_and_tabulated(tmp_path, monkeypatch):
    script = load_script("scale_study")
    data, out, doc = tmp_path / "data", tmp_path / "runs", tmp_path / "doc.md"
    fake_data(data)
    fake_run(out / "full_s15", 0.474, 6)
    fake_run(out / "abl_s15", 0.492, 8)
    fake_run(out / "full_s16", 0.483)
    fake_run(out / "baseline", 0.231)

    def no_run(*args, **kwargs):
        raise AssertionError("a finished run or present data was redone")

    # abl_s16 is missing: the one command the study would run; stop it there
    launched = []
    monkeypatch.setattr(subprocess, "Popen", lambda cmd, **kw: launched.append(cmd) or no_run())
    monkeypatch.setattr(subprocess, "run", no_run)
    monkeypatch.setattr(machines, "machine", lambda: "test machine")
    with pytest.raises(AssertionError, match="redone"):
        script.main(["--root", str(data), "--out", str(out), "--seeds", "15", "16",
                     "--doc", str(doc)])
    assert len(launched) == 1 and launched[0][-1] == f"hydra.run.dir={out / 'abl_s16'}"

    monkeypatch.setattr(script, "run_all", lambda commands, out: [])
    text = script.main(["--root", str(data), "--out", str(out), "--seeds", "15", "16",
                        "--doc", str(doc)])
    assert doc.read_text() == text
    assert "| 15 | 47.4 | 49.2 | 23.1 |" in text and "| 16 | 48.3 | missing | 23.1 |" in text
    assert "| mean ± std (1 seed) | 47.4 | 49.2 | 23.1 |" in text
    # the first target reads every seed of the full model, the second only the paired ones
    assert "| mean ± std, full model (experiment=demo) alone (2 seeds) | 47.8 ± 0.6 | | |" in text
    assert "20 AP above DBSCAN: **holds** (mean 47.8 against 43.1; per seed 2 of 2)" in text
    assert "above no consensus (model=abl_flow_both): **inconclusive** (mean 47.4 against " \
           "49.2; ahead for 0 of 1 seeds; differences -1.8; one seed)" in text
    assert "| no consensus (model=abl_flow_both) | 15 | 49.2 | 40.0 |" in text
    assert text.rstrip().endswith("Not finished: abl_s16")


@pytest.mark.parametrize("config", sorted((ROOT / "conf/scale_study").glob("*.yaml")),
                         ids=lambda path: path.stem)
def test_the_configs_name_existing_configs(config):
    cfg, _ = load_script("scale_study").load_config(config)
    assert cfg.title and cfg.seeds and set(cfg.rows) == set(cfg.row_names)
    for overrides in [*cfg.rows.values(), cfg.baseline]:
        for override in overrides:
            group, _, name = override.partition("=")
            if group in ("experiment", "model", "dataset"):
                assert (ROOT / "conf" / group / f"{name}.yaml").is_file(), override


def test_a_gap_two_seeds_cannot_resolve_is_called_so(tmp_path, monkeypatch):
    script = load_script("scale_study")
    data, out = tmp_path / "data", tmp_path / "runs"
    fake_data(data)
    for name, ap in [("full_s15", 0.474), ("abl_s15", 0.492), ("full_s16", 0.483),
                     ("abl_s16", 0.435), ("baseline", 0.231)]:
        fake_run(out / name, ap)
        (out / name / "machine.txt").write_text("test machine\n")
    # seed 15's pair from a study begun on another machine
    for name in ("full_s15", "abl_s15"):
        (out / name / "machine.txt").write_text("machine of session 25\n")
    monkeypatch.setattr(machines, "machine", lambda: "test machine")
    text = script.main(["--root", str(data), "--out", str(out), "--seeds", "15", "16",
                        "--doc", str(tmp_path / "doc.md")])
    assert ("- Machine of this document (and of every run not listed below): test machine\n"
            "- Run on machine of session 25: full_s15, abl_s15\n- Data:") in text
    assert "| mean ± std (2 seeds) | 47.8 ± 0.6 | 46.4 ± 4.0 | 23.1 |" in text
    assert ("**inconclusive** (mean 47.8 against 46.4; ahead for 1 of 2 seeds; differences "
            "-1.8, +4.8; mean +1.5, 95 % interval -40.4 to +43.4 (paired t over 2 seeds))"
            ) in text
    assert "Not finished" not in text


@pytest.mark.parametrize(
    ("full", "abl", "verdict", "interval"),
    [  # gaps of 2-2.5 AP on every seed: the interval leaves zero
        ([0.40, 0.45, 0.50], [0.38, 0.425, 0.48], "holds", "+1.4 to +2.9"),
        ([0.38, 0.425, 0.48], [0.40, 0.45, 0.50], "does not hold", "-2.9 to -1.4"),
        # a gap as large, but one whose sign flips between seeds
        ([0.40, 0.45, 0.50], [0.38, 0.47, 0.48], "inconclusive", "-5.1 to +6.4"),
    ],
)
def test_the_verdict_follows_the_paired_interval(tmp_path, monkeypatch, full, abl, verdict,
                                                 interval):
    script = load_script("scale_study")
    data, out = tmp_path / "data", tmp_path / "runs"
    fake_data(data)
    fake_run(out / "baseline", 0.231)
    for seed, (f, a) in enumerate(zip(full, abl, strict=True), start=15):
        # validation: the same until the consensus starts (epoch 2), then 1 AP apart
        fake_run(out / f"full_s{seed}", f, val=[0.1, 0.2, 0.30, 0.32])
        fake_run(out / f"abl_s{seed}", a, val=[0.1, 0.2, 0.31, 0.33 + (seed - 16) * 0.01])
    monkeypatch.setattr(machines, "machine", lambda: "test machine")
    text = script.main(["--root", str(data), "--out", str(out), "--seeds", "15", "16", "17",
                        "--doc", str(tmp_path / "doc.md")])
    assert f"above no consensus (model=abl_flow_both): **{verdict}**" in text
    assert f"95 % interval {interval} (paired t over 3 seeds)" in text
    assert ("averaged over the epochs from 2 on (the consensus acts from there; every epoch's "
            "network, so no checkpoint selection; a second view, not a target): mean 31.0 "
            "against 32.0; ahead for 0 of 3 seeds; differences -0.5, -1.0, -1.5; mean -1.0, "
            "95 % interval -2.2 to +0.2 (paired t over 3 seeds)") in text


def test_wrong_data_other_overrides_and_failed_runs_are_named(tmp_path, monkeypatch):
    script = load_script("scale_study")
    data, out, doc = tmp_path / "data", tmp_path / "runs", tmp_path / "doc.md"
    args = ["--root", str(data), "--out", str(out), "--seeds", "15", "--doc", str(doc)]
    monkeypatch.setattr(machines, "machine", lambda: "test machine")
    fake_data(data, scenes=12)
    with pytest.raises(ValueError, match="meta.json: 12 scenes, the study's config asks for 300"):
        script.main(args)
    shutil.rmtree(data)
    fake_data(data)
    # a finished run of another command in the run's folder is not taken for this one
    fake_run(out / "full_s15", 0.474, overrides=["experiment=demo", "seed=99"])
    with pytest.raises(ValueError, match="full_s15 holds a run of other overrides"):
        script.main(args)
    shutil.rmtree(out / "full_s15")
    # the run of the planned command, its overrides in another order, is kept
    planned = script.train_command(script.OmegaConf.load(
        ROOT / "conf/scale_study/articulated300.yaml"), "full", 15, data.resolve(), out.resolve())
    fake_run(out / "full_s15", 0.474, overrides=planned[-2:0:-1])
    # the ablation run fails, the baseline is not run: the document is written, then the error
    monkeypatch.setattr(script, "run_all", lambda commands, out: [f"{len(commands)} failed"])
    with pytest.raises(RuntimeError, match="runs failed .*1 failed"):
        script.main(args)
    text = doc.read_text()
    assert "| 15 | 47.4 | missing | missing |" in text
    assert text.rstrip().endswith("Not finished: abl_s15, baseline")


def test_a_killed_run_resumes_from_its_last_checkpoint_and_is_marked(tmp_path, monkeypatch):
    script = load_script("scale_study")
    data, out, doc = tmp_path / "data", (tmp_path / "runs").resolve(), tmp_path / "doc.md"
    args = ["--root", str(data), "--out", str(out), "--seeds", "15", "16", "--doc", str(doc)]
    fake_data(data)
    fake_run(out / "baseline", 0.231)
    cfg = script.OmegaConf.load(ROOT / "conf/scale_study/articulated300.yaml")
    planned = {(row, seed): script.train_command(cfg, row, seed, data.resolve(), out)
               for row in ("full", "abl") for seed in (15, 16)}
    # killed after its first checkpoint, and killed before any
    killed = out / "full_s15"
    (killed / "checkpoints").mkdir(parents=True)
    (killed / "checkpoints" / "last.ckpt").write_bytes(b"")
    (killed / ".hydra").mkdir()
    recorded = killed / ".hydra" / "overrides.yaml"
    (out / "abl_s15" / "csv").mkdir(parents=True)
    # a killed start of other data is not resumed: its checkpoint holds that data's flow memory
    recorded.write_text("".join(f"- {o}\n" for o in planned["full", 15][1:-1]
                                if not o.startswith("dataset.datamodule.root")))
    with pytest.raises(ValueError, match="full_s15 holds a run of other overrides"):
        script.resumed(planned["full", 15])
    recorded.unlink()
    with pytest.raises(ValueError, match="full_s15: a checkpoint without .hydra/overrides.yaml"):
        script.resumed(planned["full", 15])
    recorded.write_text("".join(f"- {o}\n" for o in planned["full", 15][1:-1]))
    # finished after a resume: its recorded overrides have ckpt_path=last, and it is kept
    fake_run(out / "full_s16", 0.483, overrides=[*planned["full", 16][1:-1], "ckpt_path=last"])
    fake_run(out / "abl_s16", 0.435, overrides=planned["abl", 16][1:-1])
    launched = []
    monkeypatch.setattr(script, "run_all", lambda commands, out: launched.extend(commands) or [])
    monkeypatch.setattr(machines, "machine", lambda: "test machine")
    text = script.main(args)
    resumed, fresh = launched
    assert resumed == [*planned["full", 15][:-1], "ckpt_path=last", planned["full", 15][-1]]
    assert fresh == planned["abl", 15]
    assert "| full model (experiment=demo) | 16 | 48.3 | 40.0 | 50.0 | 60.0 | 50.0 | 40.0 | " \
           "70.0 | 5 | 30.0 (since resumed) |" in text
    assert "| no consensus (model=abl_flow_both) | 16 | 43.5 | 40.0 | 50.0 | 60.0 | 50.0 | " \
           "40.0 | 70.0 | 5 | 30.0 |" in text
    assert ("Resumed from the last checkpoint of a killed start (`ckpt_path=last` added to the "
            "command above; train min counts the time since the resume): full_s16") in text
    assert text.rstrip().endswith("Not finished: full_s15, abl_s15")


def test_paired_interval_narrows_with_seeds_and_refuses_what_it_cannot_judge():
    paired_interval = load_script("scale_study").paired_interval
    gaps = np.array([-1.8, 4.8, 0.3])
    low, high = paired_interval(gaps, 0.95)
    wider_low, wider_high = paired_interval(gaps, 0.99)
    assert wider_low < low < gaps.mean() < high < wider_high
    many_low, many_high = paired_interval(np.tile(gaps, 4), 0.95)  # same spread, 12 seeds
    assert many_high - many_low < (high - low) / 2
    assert paired_interval(gaps[:1], 0.95) is None
    assert paired_interval(np.array([1.0, np.nan]), 0.95) is None
    with pytest.raises(ValueError, match=r"confidence must lie in \(0, 1\)"):
        paired_interval(gaps, 95)


def test_a_variant_study_changes_only_what_it_names(tmp_path, monkeypatch):
    script = load_script("scale_study")
    config = ROOT / "conf/scale_study/articulated300_outliers25.yaml"
    base_path = ROOT / "conf/scale_study/articulated300.yaml"
    variant, chain = script.load_config(config)
    assert chain == [config, base_path]
    # everything the variant file does not name is the base's
    own = script.OmegaConf.load(config)
    own.pop("base")
    assert variant == script.OmegaConf.merge(script.OmegaConf.load(base_path), own)
    assert variant.data.options == ["noise.outlier_fraction=0.25"]
    assert variant.seeds == [15, 16, 17, 18]
    assert "base" not in variant and variant.data.root != "data/articulated_300"
    data, out, doc = tmp_path / "data", tmp_path / "runs", tmp_path / "doc.md"
    commands = script.main(["--config", str(config), "--root", str(data), "--out", str(out),
                            "--dry-run"]).splitlines()
    assert commands[0].endswith("--scenes 300 --seed 0 noise.outlier_fraction=0.25")
    # every run carries the option, so a run that has to generate the data makes the same
    assert all("++dataset.datamodule.generate.noise.outlier_fraction=0.25" in c
               for c in commands[1:])

    def fake_generate(command, **kwargs):
        assert command[-1] == "noise.outlier_fraction=0.25"
        fake_data(data)

    monkeypatch.setattr(subprocess, "run", fake_generate)
    monkeypatch.setattr(script, "run_all", lambda commands, out: [])
    monkeypatch.setattr(machines, "machine", lambda: "test machine")
    args = ["--root", str(data), "--out", str(out), "--seeds", "15", "--doc", str(doc)]
    text = script.main(["--config", str(config), *args])
    assert text.startswith("# The unsupervised training at 300 scenes, with 25 % gross flow "
                           "outliers\n")
    assert ("Configuration: `conf/scale_study/articulated300_outliers25.yaml`, merged over "
            "`conf/scale_study/articulated300.yaml`.") in text
    assert "- Generator options: `noise.outlier_fraction=0.25`\n" in text
    record = data / "mbs-sapien" / script.GENERATED_BY
    assert record.is_file()
    # the default study refuses the variant's data instead of reading it as its own
    with pytest.raises(ValueError, match="scale_study_generator.json: the data was generated by "
                       ".*'outlier_fraction': 0.25.*asks for .*'options': {}"):
        script.main(args)
    # the same option written otherwise is the same data
    variant_file = tmp_path / "variant.yaml"
    variant_file.write_text(f"base: {base_path}\ndata:\n  options: [noise.outlier_fraction=.25]\n")
    assert "Not finished: full_s15, abl_s15" in script.main(["--config", str(variant_file),
                                                             *args])
    # data made outside the study is read by the default study, which says it is unchecked,
    # and refused by a study that asks for generator options
    record.unlink()
    text = script.main(args)
    assert "- Generator options: the defaults (not checked: the data was there before the " \
           "study, without its scale_study_generator.json)" in text
    with pytest.raises(ValueError, match="no scale_study_generator.json, so not known to be of "
                       r"the generator options \['noise.outlier_fraction=0.25'\]"):
        script.main(["--config", str(config), *args])


def test_failed_generation_leaves_no_record(tmp_path, monkeypatch):
    script = load_script("scale_study")
    data = tmp_path / "data"

    def failing_generate(command, **kwargs):
        (data / "mbs-sapien").mkdir(parents=True)  # a partial write, no meta.json
        raise subprocess.CalledProcessError(1, command)

    monkeypatch.setattr(subprocess, "run", failing_generate)
    with pytest.raises(subprocess.CalledProcessError):
        script.main(["--root", str(data), "--out", str(tmp_path / "runs"),
                     "--doc", str(tmp_path / "doc.md")])
    assert not (data / "mbs-sapien" / script.GENERATED_BY).exists()


def test_base_configs_merge_late_and_bad_chains_are_named(tmp_path):
    load_config = load_script("scale_study").load_config
    (tmp_path / "a.yaml").write_text("title: study of ${data.kind}\ndata: {kind: articulated}\n"
                                     "seeds: [1, 2]\n")
    (tmp_path / "b.yaml").write_text("base: a.yaml\ndata: {kind: rooms}\nseeds: [3]\n")
    cfg, chain = load_config(tmp_path / "b.yaml")
    assert cfg.title == "study of rooms" and cfg.seeds == [3]
    assert chain == [tmp_path / "b.yaml", tmp_path / "a.yaml"]
    (tmp_path / "c.yaml").write_text("base: missing.yaml\n")
    with pytest.raises(FileNotFoundError, match=r"c.yaml: its base .*missing.yaml does not exist"):
        load_config(tmp_path / "c.yaml")
    (tmp_path / "d.yaml").write_text("base: e.yaml\n")
    (tmp_path / "e.yaml").write_text("base: d.yaml\n")
    with pytest.raises(ValueError, match=r"e.yaml: its base chain comes back to .*d.yaml"):
        load_config(tmp_path / "d.yaml")
    with pytest.raises(FileNotFoundError, match="no scale study config"):
        load_config(tmp_path / "nothing.yaml")


def test_a_retest_study_tests_each_selected_checkpoint_again_and_judges_on_it(tmp_path,
                                                                            monkeypatch):
    script = load_script("scale_study")
    config = ROOT / "conf/scale_study/articulated300_ensemble.yaml"
    data, out, doc = tmp_path / "data", (tmp_path / "runs").resolve(), tmp_path / "doc.md"
    args = ["--config", str(config), "--root", str(data), "--out", str(out), "--seeds", "15",
            "16", "--doc", str(doc)]
    dry = script.main([*args, "--dry-run"]).splitlines()
    retests = [line for line in dry if "eval.py experiment=demo" in line]
    assert len(retests) == 4 and all("model.module.eval_rotations=8" in line for line in retests)
    assert retests[0].endswith(f"ckpt_path={out}/full_s15/checkpoints/epoch_NNN.ckpt "
                               f"hydra.run.dir={out}/full_s15/retest_rotations8")
    fake_data(data)
    fake_run(out / "baseline", 0.231)
    for name, ap, epoch in [("full_s15", 0.424, 6), ("abl_s15", 0.45, 8), ("full_s16", 0.43, 5),
                            ("abl_s16", 0.41, 3)]:
        fake_run(out / name, ap, epoch)
        (out / name / "checkpoints").mkdir()
        (out / name / "checkpoints" / f"epoch_{epoch:03d}.ckpt").write_bytes(b"")
    lost = out / "abl_s16" / "checkpoints" / "epoch_003.ckpt"
    lost.unlink()
    retested = {"full_s15": 0.452, "abl_s15": 0.46, "full_s16": 0.445}
    groups = []

    def fake_retests(commands, out):
        groups.append([script.run_dir_of(c).parent.name for c in commands])
        for command in commands:
            run_dir = script.run_dir_of(command)
            fake_run(run_dir, retested[run_dir.parent.name], overrides=command[1:-1])
        return []

    monkeypatch.setattr(script, "run_all", fake_retests)
    monkeypatch.setattr(machines, "machine", lambda: "test machine")
    # the run whose tested checkpoint is gone is named; the others are retested, two at a time
    with pytest.raises(RuntimeError, match=f"runs failed .*{lost} \\(no checkpoint to retest"):
        script.main(args)
    assert groups == [["full_s15", "abl_s15"], ["full_s16"]]
    text = doc.read_text()
    # the fake runs recorded no machine: each named, a retest below its run
    assert ("- Machine not recorded (runs from before runs wrote machine.txt): full_s15, "
            "abl_s15, full_s16, abl_s16, full_s15/retest_rotations8, abl_s15/retest_rotations8, "
            "full_s16/retest_rotations8, baseline\n") in text
    assert text.count("eval.py experiment=demo") == 4
    assert (f"seed=16 extras.num_threads=1 logger=csv model.module.eval_rotations=8 "
            f"ckpt_path={out}/full_s16/checkpoints/epoch_005.ckpt "
            f"hydra.run.dir={out}/full_s16/retest_rotations8") in text
    ensemble, single = text.split("Test AP of train.py's own test")
    assert "| 15 | 45.2 | 46.0 | 23.1 |\n| 16 | 44.5 | missing | 23.1 |" in ensemble
    assert "20 AP above DBSCAN: **holds** (mean 44.9 against 43.1; per seed 2 of 2)" in ensemble
    assert "**inconclusive** (mean 45.2 against 46.0; ahead for 0 of 1 seeds" in ensemble
    assert "| 16 | 43.0 | 41.0 | 23.1 |" in single
    assert "20 AP above DBSCAN: **does not hold** (mean 42.7 against 43.1; per seed 0 of 2)" \
        in single
    assert "| full model (experiment=demo) | 16 | 44.5 | 40.0 |" in text.split("Every retest")[1]
    assert text.rstrip().endswith("Not finished: abl_s16/retest_rotations8")
    # a rerun keeps the finished retests and does the one whose checkpoint is back; with
    # --no-train, a training run left to do is named, not started
    lost.write_bytes(b"")
    retested["abl_s16"] = 0.42
    shutil.move(out / "full_s16", tmp_path / "full_s16")
    groups.clear()
    assert script.main([*args, "--no-train"]).rstrip().endswith("Not finished: full_s16")
    assert groups == [["abl_s16"]]
    shutil.move(tmp_path / "full_s16", out / "full_s16")
    assert "Not finished" not in script.main(args)
    # a retest folder that is not this study's is refused before any training starts
    (out / "full_s16" / "metrics.json").unlink()  # a training run left to do
    shutil.rmtree(out / "full_s15" / "retest_rotations8")
    fake_run(out / "full_s15" / "retest_rotations8", 0.99)
    groups.clear()
    with pytest.raises(ValueError, match="retest_rotations8 holds metrics.json without "
                                         ".hydra/overrides.yaml"):
        script.main(args)
    assert groups == [] and not (out / "scale_study.lock").exists()


def test_a_second_study_into_the_same_folder_is_refused_while_one_runs(tmp_path):
    script = load_script("scale_study")
    out = tmp_path / "runs"
    out.mkdir()
    with script.study_lock(out), pytest.raises(RuntimeError, match=f"the scale study of process "
                                                                   f"{script.os.getpid()}"):
        with script.study_lock(out):
            pass
    # a killed study's lock (its process gone) is taken over
    (out / "scale_study.lock").write_text("999999999")
    with script.study_lock(out):
        assert (out / "scale_study.lock").read_text() == str(script.os.getpid())
    assert not (out / "scale_study.lock").exists()


def test_groups_of_side_by_side_runs_keep_the_plan_order(tmp_path, monkeypatch):
    script = load_script("scale_study")
    calls = []
    monkeypatch.setattr(script, "run_all", lambda commands, out: calls.append(commands) or
                        [f"log of {commands[-1]}"])
    assert script.run_in_groups(list("abcde"), tmp_path, 2) == ["log of b", "log of d",
                                                                 "log of e"]
    assert calls == [["a", "b"], ["c", "d"], ["e"]]
    with pytest.raises(ValueError, match="side_by_side must be at least 1, got 0"):
        script.run_in_groups(["a"], tmp_path, 0)


def test_a_study_on_an_exported_flow_exports_it_first_and_every_run_reads_it(tmp_path,
                                                                              monkeypatch):
    script = load_script("scale_study")
    config = ROOT / "conf/scale_study/articulated300_nsfp.yaml"
    data, out, doc = tmp_path / "data", (tmp_path / "runs").resolve(), tmp_path / "doc.md"
    args = ["--config", str(config), "--root", str(data), "--out", str(out), "--seeds", "15",
            "--doc", str(doc)]
    dry = script.main([*args, "--dry-run"]).splitlines()
    exports = [line for line in dry if "scripts/export_flow.py" in line]
    # after the generation, before any run: one shard per side-by-side slot
    assert dry[1:3] == exports and len(exports) == 2
    assert all("method=neural_prior flow_source=neural_prior" in line for line in exports)
    assert [line.split("shard=")[1].split()[0] for line in exports] == ["0", "1"]
    # the export reads the generated data as it is; every run and test reads the export
    assert not any("flow_source.method" in line for line in exports)
    assert all("flow_source.method=neural_prior" in line for line in dry[3:])
    fake_data(data)
    for name in ("full_s15", "abl_s15"):
        fake_run(out / name, 0.4, 3)
        (out / name / "checkpoints").mkdir()
        (out / name / "checkpoints" / "epoch_003.ckpt").write_bytes(b"")
    fake_run(out / "baseline", 0.2)
    metrics = json.loads((out / "baseline" / "metrics.json").read_text())
    (out / "baseline" / "metrics.json").write_text(json.dumps({**metrics, "EPE3D": 0.1234}))
    groups = []

    def fake_commands(commands, out):
        groups.append([c[0] for c in commands])
        for command in commands:
            if command[0] == "eval.py":
                fake_run(script.run_dir_of(command), 0.41, overrides=command[1:-1])
        return []

    monkeypatch.setattr(script, "run_all", fake_commands)
    monkeypatch.setattr(machines, "machine", lambda: "test machine")
    text = script.main(args)
    assert groups == [["scripts/export_flow.py"] * 2, ["eval.py"] * 2]
    assert ("- Cold-start flow of every run and of DBSCAN: `neural_prior`, fitted once on every "
            "pair by `scripts/export_flow.py` (overrides `flow_source=neural_prior`) in place of "
            "the generated flow; EPE3D 0.1234 on the test pairs (DBSCAN's metrics.json)\n") in text
    assert text.count("scripts/export_flow.py dataset.datamodule.root=") == 2
    # once every scene has its file, a rerun starts no export
    flows = data / "mbs-sapien" / "flow_preds" / "neural_prior"
    flows.mkdir(parents=True)
    for i in range(300):
        (flows / f"{i:06d}.npy").write_bytes(b"")
    groups.clear()
    assert "Not finished" not in script.main(args) and groups == []
    # a config naming the method only, and one naming the generated flow
    for flow, error in (("{method: nsfp}", None), ("{method: flowstep3d}", "other than the "
                                                   r"generated flow's \(flowstep3d\)")):
        variant = tmp_path / "variant.yaml"
        variant.write_text(f"base: {config.parent / 'articulated300.yaml'}\n"
                           f"data:\n  flow: {flow}\n")
        dry_run = ["--config", str(variant), "--root", str(data), "--out", str(out), "--dry-run"]
        if error:
            with pytest.raises(ValueError, match=error):
                script.main(dry_run)
        else:
            assert "method=nsfp extras.num_threads=1 shard=0" in script.main(dry_run)
    # a failed export stops the study before any training
    shutil.rmtree(flows)
    monkeypatch.setattr(script, "run_all", lambda commands, out: ["shard0.log"])
    with pytest.raises(RuntimeError, match="the flow export failed"):
        script.main(args)


def test_a_variant_drops_a_row_and_a_one_row_study_has_the_first_target_only(tmp_path,
                                                                               monkeypatch):
    script = load_script("scale_study")
    config = ROOT / "conf/scale_study/articulated300_exactflow.yaml"
    cfg, _ = script.load_config(config)
    assert list(cfg.rows) == list(cfg.row_names) == ["full"]
    assert cfg.retest_dir == "retest_rotations8"  # the ensemble study's retest is kept
    data, out, doc = tmp_path / "data", tmp_path / "runs", tmp_path / "doc.md"
    args = ["--config", str(config), "--root", str(data), "--out", str(out), "--doc", str(doc),
            "--seeds", "15", "16"]
    commands = script.main([*args, "--dry-run"]).splitlines()
    trained = [c for c in commands if " train.py " in c]
    assert len(trained) == 2 and not any("abl_flow_both" in c or "abl_s" in c for c in commands)
    assert all("++dataset.datamodule.generate.noise.outlier_fraction=0" in c for c in trained)

    fake_data(data)
    (data / "mbs-sapien" / script.GENERATED_BY).write_text(
        json.dumps(script.generator_record(cfg)) + "\n")
    for seed, ap in [(15, 0.45), (16, 0.47)]:
        fake_run(out / f"full_s{seed}", ap, val=[0.3, 0.4, 0.5])
        fake_run(out / f"full_s{seed}" / "retest_rotations8", ap + 0.01, overrides=["x=1"])
    fake_run(out / "baseline", 0.231)
    monkeypatch.setattr(script, "check_overrides", lambda *args: None)
    monkeypatch.setattr(script, "run_all", lambda commands, out: [])
    monkeypatch.setattr(machines, "machine", lambda: "test machine")
    text = script.main(args)
    assert "| seed | full model (experiment=demo) | DBSCAN (same flow) |" in text
    assert "| mean ± std (2 seeds) | 47.0 ± 1.4 | 23.1 |" in text
    assert "20 AP above DBSCAN: **holds** (mean 47.0 against 43.1; per seed 2 of 2)" in text
    assert "above no consensus" not in text and "Validation AP averaged" not in text
    assert "Not finished" not in text

    every_row = tmp_path / "none.yaml"
    every_row.write_text(f"base: {config}\nrows: {{full: null}}\n")
    with pytest.raises(ValueError, match="none.yaml: no row left to train"):
        script.load_config(every_row)
    unnamed = tmp_path / "unnamed.yaml"
    unnamed.write_text(f"base: {config}\nrows: {{abl: [experiment=demo]}}\n")
    with pytest.raises(ValueError, match=r"unnamed.yaml: the rows \['abl', 'full'\] and their "
                       r"row_names \['full'\] differ"):
        script.load_config(unnamed)
