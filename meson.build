project('tissued', 'c',
  version : '0.1.0',
  license : 'MIT',
  meson_version : '>= 1.0',
  default_options : [
    'c_std=c17',
    'warning_level=3',
    'buildtype=debugoptimized',
  ])

# Sanitizers use meson's built-in option: -Db_sanitize=address,undefined
# Warnings are errors in CI: -Dwerror=true

cc = meson.get_compiler('c')
add_project_arguments(
  cc.get_supported_arguments(['-Wshadow', '-Wstrict-prototypes', '-Wmissing-prototypes',
                              '-Wno-unused-parameter', '-D_POSIX_C_SOURCE=200809L']),
  language : 'c')

m_dep = cc.find_library('m', required : true)
cjson_dep = dependency('libcjson')
zmq_dep = dependency('libzmq')
hdf5_dep = dependency('hdf5', language : 'c')
threads_dep = dependency('threads')

inc = include_directories('include')

git = find_program('git', required : false)
git_hash = 'unknown'
if git.found()
  r = run_command(git, '-C', meson.project_source_root(), 'rev-parse', '--short=12', 'HEAD',
                  check : false)
  if r.returncode() == 0
    git_hash = r.stdout().strip()
  endif
endif
conf = configuration_data()
conf.set_quoted('TISSUED_VERSION', meson.project_version())
conf.set_quoted('TISSUED_GIT_HASH', git_hash)
configure_file(output : 'tissued_build.h', configuration : conf)
build_inc = include_directories('.')

subdir('src/engine')   # engine_dep: the physics library, no I/O
subdir('src/scene')    # scene_dep: scene JSON, protocol stages, sampling
subdir('src/h5')       # h5_dep: HDF5 recording and checkpoints
subdir('src/server')   # server_dep: the ZeroMQ daemon
subdir('src/cli')      # the tissued executable
subdir('clients')      # tissuectl and the Python client
subdir('tests')
subdir('bench')
