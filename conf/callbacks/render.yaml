# Renders validation pairs (predicted parts + motion arrows, ground truth) every N epochs to
# <run_dir>/renders/epoch_NNN/*.png and logs them to TensorBoard / wandb (with wandb.Object3D
# point clouds). Add it to the default callbacks: `python train.py callbacks=[default,render]`.
render:
  _target_: multibody.viz.RenderCallback
  every_n_epochs: 5
  num_scenes: 2
  out_dir: ${paths.output_dir}/renders
  # also write coloured PLY point clouds next to the PNGs
  ply: false
  point_size: 4.0
  dpi: 100
  up_axis: ${dataset.scale.up_axis}
