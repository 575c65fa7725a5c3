# The tissued executable: a subcommand table (main.c); `run` is run.c.
# `serve` (serve.c, the server engineer's) is built in once the file exists,
# so the tree configures and builds at every step.
fs = import('fs')

cli_src = files('main.c', 'run.c')
cli_deps = [scene_dep, engine_dep, cjson_dep, m_dep, build_info_dep]
cli_args = []
if fs.exists('serve.c')
  cli_src += files('serve.c')
  cli_args += '-DTISSUED_HAVE_SERVE=1'
  if is_variable('server_dep')
    cli_deps += get_variable('server_dep')
  endif
endif
# The HDF5 layer (--out, --restart in run.c) links in when its library exists.
if is_variable('h5_dep')
  cli_deps += get_variable('h5_dep')
  cli_args += '-DTISSUED_HAVE_H5=1'
  cli_src += files('run_h5.c')
endif

tissued_exe = executable('tissued', cli_src,
  include_directories : [inc, build_inc],
  dependencies : cli_deps,
  c_args : cli_args,
  install : true)
