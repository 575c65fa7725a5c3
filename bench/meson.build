engine_bench = executable('engine_bench', 'engine_bench.c',
  dependencies : [engine_dep],
  c_args : ['-Wno-pedantic'])
