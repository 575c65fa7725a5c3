# Clients of the tissued server: the Python package (clients/python/tissued_client),
# the tissuectl command line (C, libzmq + cJSON) and the experiment scripts.

# The Python package: installed into /usr/bin/python3's site-packages (the Debian
# python that sees python3-zmq and python3-numpy).
pymod = import('python')
py = pymod.find_installation('/usr/bin/python3', required : false)
if not py.found()
  py = pymod.find_installation('python3', required : false)
endif
tissued_client_py = files(
  'python/tissued_client/__init__.py',
  'python/tissued_client/client.py',
  'python/tissued_client/analysis.py',
  'python/tissued_client/draw.py',
  'python/tissued_client/local.py',
  'python/tissued_client/errors.py',
  'python/tissued_client/h5.py',
  'python/tissued_client/keys.py',
  'python/tissued_client/plot.py',
  'python/tissued_client/snapshot.py',
  'python/tissued_client/stream.py',
  'python/tissued_client/sweep.py',
)
if py.found()
  py.install_sources(tissued_client_py, subdir : 'tissued_client', pure : true)
endif

# tissuectl: the command-line client (C17, libzmq + cJSON).
tissuectl_exe = executable('tissuectl',
  files('tissuectl/main.c', 'tissuectl/rpc.c', 'tissuectl/commands.c', 'tissuectl/watch.c',
        'tissuectl/print.c'),
  include_directories : [inc, build_inc],
  dependencies : [cjson_dep, zmq_dep, m_dep, build_info_dep, keys_dep],
  install : true)
