# The ZeroMQ daemon: JSON-RPC 2.0 commands on a ROUTER socket, streams on XPUB.
server_src = files(
  'log.c',
  'jsonrpc.c',
  'jsonprint.c',
  'server.c',
  'commands.c',
  'run.c',
  'streams.c',
  'snapshot.c',
  'loop.c',
  'conns.c',   # control connections told apart (fd, routing id): stale waits
  'cmd_h5.c',  # record / checkpoint / restore (the HDF5 layer's)
  'zap.c',     # CURVE: the ZAP handler and the roles
  'reset.c',   # reset builds the new tissue on a worker thread
  'ratelimit.c',  # per-connection request rate
  'observe.c',    # the ensemble's measurement and the steady estimate
)
# ZeroMQ certificates: the server, `tissued keygen` and tissuectl read and write them.
# Errors are td_error values (td_fail, in the engine library).
keys_lib = static_library('tissued_keys', 'keys.c', dependencies : [zmq_dep, engine_dep])
keys_dep = declare_dependency(link_with : keys_lib, include_directories : include_directories('.'),
  dependencies : [zmq_dep, engine_dep])
server_lib = static_library('tissued_server', server_src,
  include_directories : [inc, build_inc],
  dependencies : [ensemble_dep, steady_dep, scene_dep, engine_dep, h5_dep, cjson_dep, zmq_dep, m_dep, build_info_dep, keys_dep,
    threads_dep])
server_dep = declare_dependency(link_with : server_lib,
  include_directories : [inc, include_directories('.')],
  dependencies : [ensemble_dep, steady_dep, scene_dep, engine_dep, h5_dep, cjson_dep, zmq_dep, m_dep, keys_dep, threads_dep])
