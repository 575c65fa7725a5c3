# h5_dep: HDF5 recordings (SWMR), atomic checkpoints, safe file names.
# Uses types from scene.h (td_schedule_cursor) and the ensemble layer's one mean/SE rule
# (td_ens_mean_se) for recordings of R replicas.
h5_src = files(
  'h5util.c',
  'params_type.c',
  'recorder.c',
  'checkpoint.c',
  'path.c',
)
h5_lib = static_library('tissued_h5', h5_src,
  include_directories : [inc, build_inc],
  dependencies : [engine_dep, ensemble_dep, hdf5_dep, cjson_dep, build_info_dep])
h5_dep = declare_dependency(link_with : h5_lib,
  include_directories : [inc, build_inc],
  dependencies : [engine_dep, ensemble_dep, hdf5_dep, cjson_dep])
