# Validation suite (issue 6): the asserted short mode of tests/validation/run_all.py
# (rigidity transition, yield stress, dt convergence, extremes and the regression
# scenes in regress/). About 30 s on an idle core; the full report is not a test
# (see docs/VALIDATION.md for the command that regenerates it).
python3_debian_val = python3_debian
if python3_debian_val.found() and is_variable('tissued_exe')
  test('validation-short', python3_debian_val,
    args : [files('run_all.py'), '--short', '--quiet', '--tissued', tissued_exe],
    suite : 'validation', timeout : 300)
endif
if python3_debian_val.found()
  test('validation-analysis', python3_debian_val,
    args : [files('test_analysis.py')],
    suite : 'validation', timeout : 60)
endif
# The report made from a sweep: a 16-cell campaign of the paper campaign's shape through
# clients/sweep, then paper.py --report into a copy of docs/VALIDATION.md.
if python3_debian_val.found() and is_variable('tissued_exe')
  test('validation-report', python3_debian_val,
    args : [files('test_report.py')],
    env : {'TISSUED' : tissued_exe.full_path(), 'MPLBACKEND' : 'Agg',
           'MPLCONFIGDIR' : meson.current_build_dir() / 'mplconfig'},
    depends : [tissued_exe],
    suite : 'validation', timeout : 300)
endif
