# Sweep tests (suite 'sweep'): clients/sweep with the local executor (test_sweep.py) and
# through a real single-node Slurm started by the test itself (test_slurm.py).
sweep_py = find_program('/usr/bin/python3', required : false)
if sweep_py.found() and is_variable('tissued_exe')
  sweep_env = environment()
  sweep_env.set('TISSUED', tissued_exe.full_path())
  sweep_env.set('PYTHONDONTWRITEBYTECODE', '1')
  sweep_env.set('MPLBACKEND', 'Agg')
  sweep_env.set('MPLCONFIGDIR', meson.current_build_dir() / 'mplconfig')
  foreach t : [['sweep-local', 'test_sweep.py', 240], ['sweep-slurm', 'test_slurm.py', 300]]
    test(t[0], sweep_py,
      args : ['-m', 'pytest', '-q', '-p', 'no:cacheprovider', files(t[1])],
      env : sweep_env,
      depends : [tissued_exe],
      workdir : meson.current_source_dir(),
      suite : 'sweep',
      timeout : t[2])
  endforeach
endif
