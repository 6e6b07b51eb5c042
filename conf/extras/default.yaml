# print the composed config at start
print_config: true
# threads for intra-op parallelism on CPU (null: torch's default)
num_threads: null
