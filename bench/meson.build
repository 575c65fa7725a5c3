engine_bench = executable('engine_bench', 'engine_bench.c',
  dependencies : [engine_dep],
  c_args : ['-Wno-pedantic'])

# The server's loop in process (see its header; bench/serve_bench.py measures over sockets).
serve_bench = executable('serve_bench', 'serve_bench.c',
  include_directories : [build_inc],
  dependencies : [server_dep, build_info_dep])

# Driver of bench/engine_compare (public API only, so it builds against any commit's engine);
# built here so that it keeps compiling against the current one.
engine_compare_drv = executable('engine_compare_drv', 'engine_compare.c',
  dependencies : [engine_dep])

# Ensembles (issue 10): replica-steps/s for R = 1, 2, 8, 64 at T = 1, 2 against a single sim,
# and memory per replica. `meson test -C build --benchmark ensemble` or run it directly.
ensemble_bench = executable('ensemble_bench', 'ensemble_bench.c',
  dependencies : [ensemble_dep])
benchmark('ensemble', ensemble_bench, timeout : 300)

# Cost per cell of a large tissue (issue 12): a tissue prepared once and saved, loaded by
# each timing run (seconds at N = 1e6 instead of a minute's preparation); see its header.
engine_large = executable('engine_large', 'engine_large.c',
  dependencies : [engine_dep])
