# Client tests (suite 'clients'): each runs against a real `tissued serve`
# started on free 127.0.0.1 ports with a small scene, and always stopped.
# Python tests use /usr/bin/python3 (the Debian python with zmq, numpy, h5py,
# matplotlib, pytest).

clients_env = environment()
clients_env.set('TISSUED', tissued_exe.full_path())
clients_env.set('PYTHONDONTWRITEBYTECODE', '1')
clients_env.set('MPLBACKEND', 'Agg')
# a writable matplotlib cache that persists between runs (an unwritable HOME would make
# every script invocation rebuild the font cache)
clients_env.set('MPLCONFIGDIR', meson.current_build_dir() / 'mplconfig')
clients_env.set('TISSUECTL', tissuectl_exe.full_path())
clients_test_deps = [tissued_exe, tissuectl_exe]
clients_tests = [
  ['library', 'test_library.py', 60],
  ['tissuectl', 'test_tissuectl.py', 60],
  ['h5', 'test_h5.py', 60],
  ['scripts', 'test_scripts.py', 300],
  ['daily', 'test_daily.py', 300],
  ['steady', 'test_steady.py', 60],
  ['plots', 'test_plots.py', 300],
  ['ensemble-clients', 'test_ensemble.py', 180],
]
foreach t : clients_tests
  test(t[0], python3_debian,
    args : ['-m', 'pytest', '-q', '-p', 'no:cacheprovider', files(t[1])],
    env : clients_env,
    depends : clients_test_deps,
    workdir : meson.current_source_dir(),
    suite : 'clients',
    timeout : t[2])
endforeach
