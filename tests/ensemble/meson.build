# Ensemble layer tests (suite 'ensemble'): src/ensemble against single runs.
test_ensemble = executable('test_ensemble', 'test_ensemble.c',
  include_directories : test_inc, dependencies : [ensemble_dep])
foreach t : ['seed', 'replica_is_single_run', 'threads', 'measure', 'instability',
             'instability_substeps', 'schedule', 'params', 'create_errors', 'memory', 'from_sims']
  test('ensemble-' + t, test_ensemble, args : [t], suite : 'ensemble', timeout : 60)
endforeach
