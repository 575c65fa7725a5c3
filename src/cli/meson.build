# The tissued executable: a subcommand table (main.c); `run` is run.c (+ run_h5.c, its
# HDF5 output and restart), `serve` is serve.c.
tissued_exe = executable('tissued', files('main.c', 'run.c', 'run_edit.c', 'run_h5.c', 'serve.c'),
  include_directories : [inc, build_inc],
  dependencies : [ensemble_dep, scene_dep, engine_dep, h5_dep, server_dep, cjson_dep, m_dep, build_info_dep],
  install : true)
