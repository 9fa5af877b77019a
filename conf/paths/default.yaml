root_dir: .
output_dir: ${hydra:runtime.output_dir}
log_dir: ${paths.output_dir}
