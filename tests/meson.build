# check.h, the C tests' shared minimal harness
test_inc = include_directories('include')
# The Debian python (/usr/bin/python3 sees the python3-* modules). Required: without it
# the Python tests would silently vanish from the count.
python3_debian = find_program('/usr/bin/python3', required : true)
subdir('engine')
subdir('scene')
subdir('steady')
subdir('ensemble')
subdir('h5')
subdir('server')
subdir('clients')
subdir('dashboard')
subdir('validation')
subdir('sweep')
