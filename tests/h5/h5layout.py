"""The structure of an HDF5 file as text, one line per link: path, what it is (group,
dataset with dtype and shape, its first axis written 'n' when it can grow), which earlier
path it is a hard link to, and its attributes (name, dtype, shape). Values are left out.

    /usr/bin/python3 tests/h5/h5layout.py FILE [TISSUED]     # print it

tests/h5/test_ens_h5.py compares recordings and checkpoints of one replica with the
manifests in tests/h5/layout_r1_*.txt, taken from files written before ensembles existed:
an R = 1 file keeps the single-run layout exactly.
"""
import re
import sys

import h5py


def _dt(dtype):
    """A dtype's text; fixed-length strings without their length (it follows the content)."""
    return re.sub(r"\|S\d+", "|S", dtype.str)


def _attrs(obj, params):
    out = []
    for name in sorted(obj.attrs):
        if name in params:
            if "@<params>" not in out:
                out.append("@<params>")
            continue
        a = obj.attrs.get_id(name)
        out.append("@%s:%s%s" % (name, _dt(a.dtype), list(a.shape)))
    return " ".join(out)


def manifest(path, params=()):
    """params: names of the parameter table's live rows; attributes and compound members of
    those names are written as one '<params>' (the table grows by design: HDF5 types follow
    it), so a manifest pins the layout around them."""
    params = set(params)
    lines, seen = [], {}
    with h5py.File(path, "r") as f:
        def walk(group, prefix):
            for name in sorted(group):
                full = prefix + "/" + name
                link = group.get(name, getlink=True)
                if not isinstance(link, h5py.HardLink):
                    lines.append("%s link %s" % (full, type(link).__name__))
                    continue
                obj = group[name]
                addr = h5py.h5o.get_info(obj.id).addr
                if addr in seen:
                    lines.append("%s = %s" % (full, seen[addr]))
                    continue
                seen[addr] = full
                if isinstance(obj, h5py.Group):
                    lines.append(("%s group %s" % (full, _attrs(obj, params))).rstrip())
                    walk(obj, full)
                else:
                    shape = list(obj.shape)
                    if obj.maxshape and obj.maxshape[0] is None:
                        shape[0] = "n"
                    if obj.dtype.names:
                        members = []
                        for k in obj.dtype.names:
                            m = "<params>" if k in params else "%s:%s" % (k, _dt(obj.dtype[k]))
                            if m not in members:
                                members.append(m)
                        dt = "{" + ",".join(members) + "}"
                    else:
                        dt = _dt(obj.dtype)
                    lines.append(("%s dataset %s%s %s" % (full, dt, shape, _attrs(obj, params))).rstrip())
        lines.append(("/ group %s" % _attrs(f, params)).rstrip())
        walk(f, "")
    return lines


def live_params(tissued):
    """The live rows' names, from `tissued run --params-json`."""
    import json
    import subprocess
    out = subprocess.run([tissued, "run", "--params-json"], capture_output=True, text=True,
                         check=True, timeout=30).stdout
    return [p["name"] for p in json.loads(out) if p.get("live")]


if __name__ == "__main__":
    # h5layout.py FILE [TISSUED]: with TISSUED, the parameters are folded into <params>
    names = live_params(sys.argv[2]) if len(sys.argv) > 2 else ()
    print("\n".join(manifest(sys.argv[1], names)))
