engine_src = files(
  'rng.c',
  'params.c',
  'lattice.c',
  'topology.c',
  'forces.c',
  't1.c',
  'step.c',
  'measure.c',
  'state.c',
  'sim.c',
)
# -fno-math-errno lets sqrt compile to one instruction; the engine never reads errno.
engine_lib = static_library('tissued_engine', engine_src,
  c_args : ['-fno-math-errno'],
  include_directories : inc,
  dependencies : [m_dep])
engine_dep = declare_dependency(link_with : engine_lib,
  include_directories : inc,
  dependencies : [m_dep])
