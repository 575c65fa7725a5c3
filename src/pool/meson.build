# td_pool: fork-join worker threads, shared by the engine (threads over one large tissue)
# and, later, an ensemble layer (replicas of a scene); no global state.
pool_lib = static_library('tissued_pool', files('pool.c'),
  include_directories : inc,
  dependencies : [threads_dep])
pool_dep = declare_dependency(link_with : pool_lib,
  include_directories : inc,
  dependencies : [threads_dep])
