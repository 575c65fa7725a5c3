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
# -fno-trapping-math lets comparisons become selects (no FP exception flags are read; NaN and
# infinity results are unchanged).
# The per-edge, per-cell and per-vertex loops are written to vectorise; GCC 12's -O2 only
# tries the "very cheap" cases, so the engine asks for the vectoriser with its normal cost
# model. -Dcpu=native adds -march=native (AVX2/AVX-512 where the machine has them; the
# binary then runs only on such machines). The portable build carries an AVX2 build of the
# hot passes besides the baseline one and takes it where the CPU has AVX2 (sim_internal.h,
# TD_PASS); -ffp-contract=off keeps a*b+c two roundings in every build and C mode (GNU C and
# clang would fuse it where FMA is enabled), so both give the same numbers bit for bit.
# bench/engine_compare reads engine_c_args.
engine_c_args = ['-fno-math-errno', '-fno-trapping-math', '-ftree-vectorize',
                 '-fvect-cost-model=dynamic', '-ffp-contract=off']
if get_option('cpu') == 'native'
  engine_c_args += cc.get_supported_arguments(['-march=native'])
endif
engine_lib = static_library('tissued_engine', engine_src,
  c_args : engine_c_args,
  include_directories : inc,
  dependencies : [m_dep, pool_dep])
engine_dep = declare_dependency(link_with : engine_lib,
  include_directories : inc,
  dependencies : [m_dep, pool_dep])
