# Ensemble layer tests (suite 'ensemble'): src/ensemble against single runs.
test_ensemble = executable('test_ensemble', 'test_ensemble.c',
  include_directories : test_inc, dependencies : [ensemble_dep, threads_dep])
foreach t : ['seed', 'replica_is_single_run', 'threads', 'measure', 'instability',
             'instability_substeps', 'schedule', 'params', 'create_errors', 'cancel_from_thread', 'from_sims']
  test('ensemble-' + t, test_ensemble, args : [t], suite : 'ensemble', timeout : 60)
endforeach

# `tissued run` over an ensemble, against single runs and numpy.
test('ensemble-run_cli', python3_debian,
  args : [files('test_run_ensemble.py'), tissued_exe],
  suite : 'ensemble', timeout : 120)
