# HDF5 layer tests (suite 'h5'): safe paths, checkpoints, recording, exact restart.
test_path = executable('test_h5_path', 'test_path.c', dependencies : [h5_dep],
  include_directories : test_inc)
test('h5-safe-path', test_path, suite : 'h5', timeout : 30)

test_ckpt = executable('test_h5_ckpt', 'test_ckpt.c', dependencies : [h5_dep],
  include_directories : test_inc)
foreach t : ['roundtrip', 'restart', 'errors']
  test('h5-ckpt-' + t, test_ckpt, args : [t], suite : 'h5', timeout : 60)
endforeach
# Byte flips: HDF5 1.10.8 leaks inside H5Fopen on a damaged object header (not our code);
# under AddressSanitizer only those leaks, in libhdf5, are suppressed.
test('h5-ckpt-flips', test_ckpt, args : ['flips'], suite : 'h5', timeout : 120,
  env : ['LSAN_OPTIONS=suppressions=' + meson.current_source_dir() / 'lsan-hdf5.supp'])

# The recorder's observables are the sample table's (a quantity of the table not recorded
# fails here).
test_quantities = executable('test_h5_quantities', 'test_quantities.c', dependencies : [h5_dep],
  include_directories : test_inc)
test('h5-quantities', test_quantities, suite : 'h5', timeout : 30)

# End to end through `tissued run`.
test('h5-restart-cli', python3_debian,
  args : [files('test_restart_cli.py'), tissued_exe],
  suite : 'h5', timeout : 120)
test('h5-restart-errors', python3_debian,
  args : [files('test_restart_errors.py'), tissued_exe],
  suite : 'h5', timeout : 60)
test('h5-periodic', python3_debian,
  args : [files('test_periodic.py'), tissued_exe],
  suite : 'h5', timeout : 90)
test('h5-swmr-kill', python3_debian,
  args : [files('test_swmr_kill.py'), tissued_exe, meson.project_source_root()],
  suite : 'h5', timeout : 90)
test('h5-server-restart', python3_debian,
  args : [files('test_server_restart.py')],
  env : ['TISSUED=' + tissued_exe.full_path()],
  depends : tissued_exe,
  suite : 'h5', timeout : 90)
test('h5-json-exact', python3_debian,
  args : [files('test_json_exact.py'), tissued_exe],
  suite : 'h5', timeout : 60)
test('h5-write-failure', find_program('bash'),
  args : [files('test_write_failure.sh'), tissued_exe],
  suite : 'h5', timeout : 60)
test('h5-layout-doc', python3_debian,
  args : [files('test_layout_doc.py'), tissued_exe, meson.project_source_root()],
  suite : 'h5', timeout : 60)

# The server's record / checkpoint / restore, in process (needs the server library).
test_server_h5 = executable('test_h5_server', 'test_server_h5.c',
  dependencies : [server_dep, h5_dep],
  include_directories : test_inc)
test('h5-server', test_server_h5, suite : 'h5', timeout : 60)

# Not a test: per-operation recording costs for tools/h5_bench.py.
h5_bench_ops = executable('h5_bench_ops', 'bench_ops.c', dependencies : [h5_dep])

# Hostile file handling through the server (exclusive temporaries, the recorded file, reset's
# scene_file): issue 13.
test_server_files = executable('test_h5_server_files', 'test_server_files.c',
  dependencies : [server_dep, h5_dep],
  include_directories : test_inc)
test('h5-server-files', test_server_files, suite : 'h5', timeout : 60)

# Ensembles (issue 10): recordings and checkpoints of R replicas. test_ens is also the helper
# test_ens_h5.py drives (files read with h5py, restart across processes).
test_ens = executable('test_h5_ens', 'test_ens.c', dependencies : [h5_dep, ensemble_dep],
  include_directories : test_inc)
test('h5-ens-errors', test_ens, args : ['errors'], suite : 'h5', timeout : 60)
test('h5-ens-flips', test_ens, args : ['flips'], suite : 'h5', timeout : 120,
  env : ['LSAN_OPTIONS=suppressions=' + meson.current_source_dir() / 'lsan-hdf5.supp'])
test('h5-ens-files', python3_debian,
  args : [files('test_ens_h5.py'), test_ens, tissued_exe, meson.project_source_root()],
  suite : 'h5', timeout : 120)

# The attributes and dtypes HDF5_LAYOUT.md promises, read with h5py against the parameter table.
test('h5-layout-types', python3_debian,
  args : [files('test_layout_types.py'), tissued_exe, meson.project_source_root()],
  suite : 'h5', timeout : 60)
test('h5-ens-run', python3_debian,
  args : [files('test_ens_run.py'), tissued_exe, test_ens, meson.project_source_root()],
  suite : 'h5', timeout : 120)
test('h5-server-ens', python3_debian,
  args : [files('test_server_ens.py')],
  env : ['TISSUED=' + tissued_exe.full_path()],
  depends : tissued_exe,
  suite : 'h5', timeout : 120)
# A failing checkpoint, restore or recording reaches tissued run, the server's reply and
# tissuectl with the library's whole message (its prefixes included), word for word.
test('h5-error-messages', python3_debian,
  args : [files('test_error_messages.py'), tissued_exe, tissuectl_exe],
  depends : [tissued_exe, tissuectl_exe],
  suite : 'h5', timeout : 180)
