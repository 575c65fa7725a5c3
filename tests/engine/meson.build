test_engine = executable('test_engine', 'test_engine.c',
  include_directories : test_inc,
  dependencies : [engine_dep])
foreach t : ['hexagon', 'forces_fd', 'sheared_active_run', 'stress', 'lees_edwards',
             'determinism', 'state_roundtrip', 'blowup', 'collapse', 'params', 'prepare', 'heun',
             'stress_energy', 't1_geometry', 'pinned', 'vertex_noise']
  test('engine-' + t, test_engine, args : [t], suite : 'engine', timeout : 120)
endforeach

test_internal = executable('test_engine_internal', 'test_internal.c',
  include_directories : test_inc,
  dependencies : [engine_dep],
  c_args : ['-Wno-pedantic'])
foreach t : ['t1_near_list', 't1_journal', 'noise_blocks', 'sincos', 'ziggurat', 'threads',
             'avx2_path', 'near_scan']
  test('engine-' + t, test_internal, args : [t], suite : 'engine', timeout : 120)
endforeach

test_pool = executable('test_pool', 'test_pool.c',
  include_directories : test_inc,
  dependencies : [pool_dep])
test('engine-pool', test_pool, suite : 'engine', timeout : 120)

test_cancel = executable('test_prepare_cancel', 'test_prepare_cancel.c',
  include_directories : test_inc,
  dependencies : [engine_dep, dependency('threads')])
foreach t : ['preset', 'from_thread', 'unset_same', 'create_preset', 'create_unset_same']
  test('engine-prepare_cancel_' + t, test_cancel, args : [t], suite : 'engine', timeout : 120)
endforeach

test_arrays = executable('test_engine_arrays', 'test_arrays.c',
  include_directories : test_inc,
  dependencies : [engine_dep],
  c_args : ['-Wno-pedantic'])
test('engine-arrays', test_arrays, suite : 'engine', timeout : 120)
