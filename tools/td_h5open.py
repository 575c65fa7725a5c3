#!/usr/bin/python3
"""Open a tissued recording safely, repairing it after a crashed writer.

A recording is written with SWMR. While the writer runs, open it with
    h5py.File(path, "r", libver="latest", swmr=True)
and call .refresh() on a dataset to see new samples. If the writer was killed
(kill -9, power loss), the file still says "open for writing": a plain
h5py.File(path, "r") fails with "file is already open for write"; a SWMR
reader still opens it. `h5clear -s FILE` clears that flag; afterwards the file
opens normally and holds every sample up to the writer's last flush.

This tool does that for you: if the plain open fails and no process on this
machine has the file open, it runs `h5clear -s` (in place) and opens again; if
a writer is alive it opens in SWMR mode instead and never touches the file.

    /usr/bin/python3 tools/td_h5open.py FILE.h5          # repair if needed, print a summary
    /usr/bin/python3 tools/td_h5open.py --no-repair FILE # only report

From Python:  sys.path.insert(0, "tools"); from td_h5open import open_recording
"""
import os
import shutil
import subprocess
import sys

import h5py


def writer_alive(path):
    """True if some process we can see has path open (Linux /proc)."""
    target = os.path.realpath(path)
    me = os.getpid()
    for pid in os.listdir("/proc"):
        if not pid.isdigit() or int(pid) == me:
            continue
        fd_dir = "/proc/%s/fd" % pid
        try:
            for fd in os.listdir(fd_dir):
                try:
                    if os.readlink(os.path.join(fd_dir, fd)) == target:
                        return True
                except OSError:
                    pass
        except OSError:
            pass
    return False


def needs_clear(exc):
    return "already open for write" in str(exc) or "h5clear" in str(exc)


def h5clear(path):
    exe = shutil.which("h5clear") or "/usr/bin/h5clear"
    r = subprocess.run([exe, "-s", path], capture_output=True, text=True)
    if r.returncode != 0:
        raise OSError("h5clear -s %s failed: %s" % (path, (r.stderr or r.stdout).strip()))


def open_recording(path, repair=True):
    """Return (h5py.File, how): how is 'plain', 'swmr' (writer alive or no repair) or
    'repaired' (the consistency flag of a crashed writer was cleared)."""
    try:
        return h5py.File(path, "r"), "plain"
    except OSError as e:
        if not needs_clear(e):
            raise
    if not repair or writer_alive(path):
        return h5py.File(path, "r", libver="latest", swmr=True), "swmr"
    h5clear(path)
    return h5py.File(path, "r"), "repaired"


def series(f, name):
    """(step, time, value) of an observable, cut to the shortest (after a crash the
    shared step/time and a value dataset may differ by the samples after the last flush)."""
    g = f["observables"][name]
    n = min(g["step"].shape[0], g["time"].shape[0], g["value"].shape[0])
    return g["step"][:n], g["time"][:n], g["value"][:n]


def main(argv):
    repair = True
    args = [a for a in argv[1:]]
    if "--no-repair" in args:
        repair = False
        args.remove("--no-repair")
    if len(args) != 1 or args[0].startswith("-"):
        print(__doc__.strip().splitlines()[0], file=sys.stderr)
        print("usage: td_h5open.py [--no-repair] FILE.h5", file=sys.stderr)
        return 2
    path = args[0]
    try:
        f, how = open_recording(path, repair)
    except OSError as e:
        print("td_h5open: %s: %s" % (path, e), file=sys.stderr)
        return 1
    with f:
        prov = f.get("provenance")
        fmt = prov.attrs.get("format", b"?") if prov is not None else b"?"
        fmt = fmt.decode() if isinstance(fmt, bytes) else str(fmt)
        print("%s: opened (%s), format %s" % (path, how, fmt))
        if prov is not None and "replicas" in prov.attrs:
            # an ensemble (docs/HDF5_LAYOUT.md "Ensembles"): values are means, snapshots per replica
            print("  replicas: %d" % int(prov.attrs["replicas"]))
        if "observables" in f:
            step, _, sxy = series(f, "stress_xy")
            last = int(step[-1]) if len(step) else None
            print("  samples: %d (last step %s)" % (len(step), last))
        if "particles/vertices/position" in f:
            print("  snapshots: %d%s" % (f["particles/vertices/position/value"].shape[0],
                                         " (per replica)" if "replicas" in f else ""))
        if prov is not None and "last_flush_utc" in prov:
            print("  last flush: %s" % prov["last_flush_utc"][()].decode().rstrip("\0"))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
