# Ensembles: R replicas of one scene stepped in parallel on a td_pool (no I/O).
ensemble_lib = static_library('tissued_ensemble',
  files('seed.c', 'ens.c', 'step.c', 'measure.c', 'schedule.c', 'sample.c'),
  include_directories : inc,
  dependencies : [scene_dep, pool_dep])
ensemble_dep = declare_dependency(link_with : ensemble_lib,
  include_directories : inc,
  dependencies : [scene_dep, pool_dep])
