"""The check helper of the HDF5 layer's test scripts: check() records a failure and
carries on, finish() prints the count and exits non-zero if there was any."""
import sys

failures = 0


def check(cond, msg):
    global failures
    if not cond:
        failures += 1
        print("FAIL:", msg, file=sys.stderr)


def finish():
    print("failures:", failures)
    sys.exit(1 if failures else 0)
