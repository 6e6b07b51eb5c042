# What the reproduction study (`python -m studies reproduce_small`, `make reproduce-small` /
# `make reproduce`) runs. A size file (reproduce_small.yaml, reproduce_full.yaml;
# reproduce_smoke.yaml for the tests) has this one in its defaults list and holds the budgets:
# data sizes, training lengths, seeds, grid values.
# Every row is a train.py / eval.py run with the Hydra overrides built from this file, so the
# document can print the exact command of each row. Every row of the tables, the pilot study
# (a) and the sensitivity grid runs an experiment, conf/experiment/<dataset>_<row>.yaml (a
# learned row's dataset and model config, a classical baseline's dataset and model, a pilot
# row's net, pairs and test rotation; studies.reproduction.row_experiment), the overrides
# adding the size's data and budget (and a grid cell's alpha and tau).

kind: reproduction
size: base
# run folders (finished runs are kept: rerun to resume) and the document written
out: logs/reproduce/${size}
doc: docs/results.md
# the groups to run and write (studies.reproduction.GROUPS), e.g. groups=[table2,pilot_c]
groups: [table2, table1, table34, pilot_a, pilot_c, sensitivity, complexity]
# folder of the generated datasets (null: the runs' paths.data_dir, data/)
data_dir: null
# the runs one after the other in this process (no start-up per run)
side_by_side: 1
# false drops the size's wall-clock caps (trainer.max_time): every run trains its full
# max_epochs, so the numbers do not depend on the machine's speed (the time does); it changes
# every training command, so a capped study's runs are retrained, not reused
time_caps: true
# a finished run of an older plan (other budgets, data or seeds) in a run folder is redone
replace_other_plans: true
# training seed of a row's first run (the authors' seed); run k of a row uses seed + k
seed: 10
# runs per row of the main table (Table 2's learned rows)
seeds: 3
# runs per row of every other learned row (Table 1 ablations, Tables 3/4, pilots, grid)
other_seeds: 1

overrides:
  # every train.py and eval.py run: quiet, no progress bars
  common:
    - extras.print_config=false
    - trainer.enable_progress_bar=false
  # every train.py run (eval.py has no callbacks to drop)
  train_common:
    - callbacks.rich_progress_bar=null
    - callbacks.model_summary=null
  # every run of this size (the size files: batch sizes, test limits)
  size: []
  # every run with a network (training, its evaluations, the motion probe): smoke's tiny net
  net: []
  # every train.py run (the size files put the training budget here)
  train: []
  # per dataset, every train.py run on it, after (winning over) `train`
  train_datasets: {}
  # per dataset, every run on it (the size files put data root, scenes and points here)
  datasets:
    articulated: []
    rooms: []
    rooms_single_view: []
    traffic: []

# the classical baselines (eval.py experiment=<dataset>_<name>, training-free)
baselines: [dbscan, ward, ssc, trajaffn]

# Table 2 analogue (SAPIEN in the paper): the learned rows get `seeds` runs each
table2:
  dataset: articulated
  models: [ours_unsup, ours_sup, ogc_style]
  # the model config of a row named otherwise: OGC's recipe (non-equivariant backbone, fixed
  # cold-start flow, no consensus) is Table 1's first ablation row
  configs: {ogc_style: abl_no_se3}

# Table 1 analogue: the ablation rows, as in the paper's order (row 6 is the full model)
table1:
  dataset: articulated
  rows:
    - {model: abl_no_se3, label: "no SE(3) features (past flow)"}
    - {model: abl_global, label: "SE(3) features, global invariance (past flow)"}
    - {model: abl_point_inv, label: "+ point-level invariance (past flow)"}
    - {model: abl_flow_current, label: "current flow only (alpha 0)"}
    - {model: abl_flow_both, label: "past + current flow (alpha 0.9)"}
    - {model: ours_unsup, label: "+ consensus (full model)"}

# Tables 3 / 4 analogues (OGC-DR, OGC-DRSV, KITTI-SF in the paper)
table34:
  datasets: [rooms, rooms_single_view, traffic]
  models: [ours_unsup, ours_sup]

# Pilot study (a): the segmentation head trained on the first frames only, tested on all
# frames and on randomly SO(3)-rotated scenes. Supervised (GT masks) so that the comparison
# isolates the backbone's invariance from the unsupervised objective. Each row is an
# experiment (studies.reproduction.row_experiment): per net, the training run
# conf/experiment/articulated_pilot_a_<net>.yaml and the tests of its checkpoint
# articulated_pilot_a_<net>_all.yaml and articulated_pilot_a_<net>_<test_rotation>.yaml.
# `model`, `train_pairs` and `test_rotation` say what those experiments set, for the document
# (tests/test_studies_experiments.py checks that they agree).
pilot_a:
  dataset: articulated
  model: ours_sup
  # non-equivariant, global equivariance, point-level invariance
  nets: [pointconv, epn_global, epn]
  # training pairs (and those of the training run's own val / test): frame 0 as the first
  # frame of every pair
  train_pairs: [[0, 1]]
  # training-length overrides of this group's runs, after (winning over) overrides.train:
  # one pair per object is a sixth of the other rows' pairs per epoch
  budget: []
  # Augmentation.rotation of the rotated test (multibody.data.common.random_rotation), and
  # the name of its rows and experiments
  test_rotation: so3

# Pilot study (c): the motion head alone on ground-truth masks (Kabsch of the GT flow as the
# target), trained on the train categories, tested on the unseen test categories
pilot_c:
  dataset: articulated
  # with part-level equivariance (60 anchors) and without (quaternion regression)
  nets: [epn, pointconv]
  steps: 100
  batch_size: 8
  lr: 1.0e-3
  # false: the backbone stays at its (seeded) initialisation, only the motion head learns
  train_backbone: false
  # frames scored per split (null: all pairs of the split)
  eval_pairs: null

# Sensitivity to alpha (weight of the old flow) and tau (consensus temperature): test AP
sensitivity:
  dataset: articulated
  model: ours_unsup
  alpha: [0.5, 0.9]
  tau: [0.5, 2.0]

# Parameters and GFLOPs (benchmarks/complexity.py, one 512-point frame pair)
complexity:
  nets: [epn, epn_global, pointconv]
  points: 512
  radius: 0.2
  slots: 8

# segmentation renders (multibody.viz) of the first test scenes by the Table 2 full model
renders:
  scenes: 3
  dpi: 80

# The paper's numbers (Zhong et al., NeurIPS 2023, Tables 1-2 and the pilot studies): AP in percent per dataset and model, Table 1 AP per
# ablation row, pilot (c) angular errors in degrees, model size.
paper:
  ap:
    articulated: {ours_unsup: 63.8, ogc_style: 55.6, dbscan: 6.3, ward: 17.4, ssc: 9.5, trajaffn: 6.2}
    rooms: {ours_unsup: 93.9, ogc_style: 92.3, dbscan: 73.9, ward: 72.3, ssc: 74.5}
    rooms_single_view: {ours_unsup: 88.1, ogc_style: 86.8}
    traffic: {ours_unsup: 53.6, ogc_style: 54.4}
  table1_ap: {abl_no_se3: 45.2, abl_global: 51.7, abl_point_inv: 55.3, abl_flow_current: 54.8,
              abl_flow_both: 57.0, ours_unsup: 63.8}
  # pilot (c): seen -> unseen categories; the paper gives "less than 2 degrees more" for the
  # equivariant head and these two numbers for the non-equivariant one
  pilot_c_rot_err: {pointconv: [5.69, 20.77]}
  params: 0.25e6
  gflops: 0.92

# What "far" means when the document checks the paper's orderings on the measured numbers
orderings:
  # learned models "far above" the classical baselines: at least this much AP (fraction)
  far_margin_ap: 0.10
  # the equivariant backbone "loses far less" AP under rotation: at most this fraction of the
  # non-equivariant backbone's loss
  far_ratio: 0.5
  # ... decided only when both backbones reach at least this AP (fraction) upright
  min_upright_ap: 0.10

# Seconds per job for the printed estimate (measured on the 2-core development machine by the
# size files; a job already done counts 0)
estimate:
  train: {articulated: 120, rooms: 120, rooms_single_view: 120, traffic: 120}
  eval: {articulated: 20, rooms: 30, rooms_single_view: 30, traffic: 30}
  motion_probe: 60
  complexity: 20
  # generating a dataset, counted while no run on it is done
  data: {articulated: 30, rooms: 60, rooms_single_view: 60, traffic: 60}
  report: 60
