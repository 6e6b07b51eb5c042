# Project root: MULTIBODY_ROOT if set, else the directory train.py was launched from.
root_dir: ${oc.env:MULTIBODY_ROOT,${hydra:runtime.cwd}}
data_dir: ${paths.root_dir}/data
log_dir: ${paths.root_dir}/logs
output_dir: ${hydra:runtime.output_dir}
