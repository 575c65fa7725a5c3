# td_steady: the steady-state estimate of an ensemble's stress (pure, no I/O).
steady_lib = static_library('tissued_steady', files('steady.c'),
  include_directories : inc,
  dependencies : [engine_dep, m_dep])
steady_dep = declare_dependency(link_with : steady_lib,
  include_directories : inc,
  dependencies : [engine_dep, m_dep])
