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

# tissued_build.h: the version, and the git commit of the build, regenerated at
# every build (vcs_tag) so that files and --version never name a stale commit.
# Targets that include it depend on build_info_dep.
conf = configuration_data()
conf.set_quoted('TISSUED_VERSION', meson.project_version())
conf.set('GIT_HASH', '@GIT_HASH@') # left for vcs_tag
build_h_in = configure_file(input : 'src/tissued_build.h.in', output : 'tissued_build.h.in',
  configuration : conf)
build_h = vcs_tag(input : build_h_in, output : 'tissued_build.h',
  command : ['git', '-C', meson.project_source_root(), 'rev-parse', '--short=12', 'HEAD'],
  fallback : 'unknown', replace_string : '@GIT_HASH@')
build_inc = include_directories('.')
build_info_dep = declare_dependency(sources : build_h, include_directories : build_inc)

subdir('src/pool')     # pool_dep: worker threads (engine passes, later ensembles)
subdir('src/engine')   # engine_dep: the physics library, no I/O
subdir('src/scene')    # scene_dep: scene JSON, protocol stages, sampling
subdir('src/steady')   # steady_dep: the steady-state estimate, no I/O
subdir('src/ensemble') # ensemble_dep: R replicas of a scene stepped on a pool
subdir('src/h5')       # h5_dep: HDF5 recording and checkpoints
subdir('src/server')   # server_dep: the ZeroMQ daemon
subdir('src/cli')      # the tissued executable
subdir('clients')      # tissuectl and the Python client
subdir('tests')
subdir('bench')
