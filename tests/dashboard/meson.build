# The browser dashboard (suite 'dashboard'): clients/dashboard driven by a real headless
# Chromium (Debian's chromium, chromium-driver, python3-selenium; tools/setup installs
# them) against a real `tissued serve` on free 127.0.0.1 ports. Screenshots are kept in
# this build dir (dashboard-*.png).
dashboard_env = environment()
dashboard_env.set('TISSUED', tissued_exe.full_path())
dashboard_env.set('PYTHONDONTWRITEBYTECODE', '1')
dashboard_env.set('DASHBOARD_ARTIFACTS', meson.current_build_dir())
foreach t : [['dashboard-keys', 'test_gateway_keys.py', 120],
           ['dashboard-units', 'test_gateway_units.py', 60], ['dashboard-ensemble', 'test_gateway_ensemble.py', 120],
           ['dashboard-old-server', 'test_gateway_old_server.py', 120], ['dashboard-idle', 'test_gateway_idle.py', 120]]
  test(t[0], python3_debian,
    args : ['-m', 'pytest', '-q', '-p', 'no:cacheprovider', files(t[1])],
    env : dashboard_env,
    depends : [tissued_exe],
    workdir : meson.current_source_dir(),
    suite : 'dashboard',
    timeout : t[2])
endforeach
# test_dashboard.py in groups (its GROUPS), one server + gateway + browser each, so that no
# one time bound covers all its browser tests
foreach g : ['view', 'controls', 'restarts']
  group_env = environment()
  group_env.set('TISSUED', tissued_exe.full_path())
  group_env.set('PYTHONDONTWRITEBYTECODE', '1')
  group_env.set('DASHBOARD_ARTIFACTS', meson.current_build_dir())
  group_env.set('DASHBOARD_GROUP', g)
  test('dashboard-' + g, python3_debian,
    args : ['-m', 'pytest', '-q', '-p', 'no:cacheprovider', files('test_dashboard.py')],
    env : group_env,
    depends : [tissued_exe],
    workdir : meson.current_source_dir(),
    suite : 'dashboard',
    timeout : 600)
endforeach
