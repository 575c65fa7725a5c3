"""Read tissued HDF5 files (docs/HDF5_LAYOUT.md) into the client's objects.

    from tissued_client.h5 import Recording
    with Recording("run.h5") as rec:
        obs = rec.observables()          # dict of numpy arrays: step, time, strain, stress_xy, ...
        snap = rec.snapshot(-1)          # the last frame, a Snapshot like the live ones
        for s in rec.snapshots(): ...

    snap = read_checkpoint("ckpt.h5")    # a checkpoint's state as a Snapshot

Ensembles (R > 1 replicas, docs/HDF5_LAYOUT.md "Ensembles"): rec.replicas is R and
rec.replica_seeds their seeds; observables() gives the ensemble means under the usual names
plus `<name>_se` (standard errors, as the live stream's); observables(replica=r) one replica's
series, as its single run would have recorded them; per_replica("stress_xy") the [n, R] array;
snapshot(k, replica=r) and read_checkpoint(path, replica=r) one replica's tissue.

Needs python3-h5py. Recordings still being written are opened with SWMR
(swmr=True); a series is cut to the shortest of its step/time/value datasets,
as the layout asks. A file whose writer was killed needs `h5clear -s` first
(tools/td_h5open.py).
"""
import json

import numpy as np

from .snapshot import Snapshot

try:
    import h5py
except ImportError as e:  # pragma: no cover - Debian ships python3-h5py
    h5py = None
    _IMPORT_ERROR = e

CELL_FIELDS = ("A0", "P0", "area", "perimeter", "polarity", "tension", "pressure")


def _require_h5py():
    if h5py is None:
        raise ImportError("reading HDF5 needs h5py (Debian: python3-h5py): %s" % _IMPORT_ERROR)


def _text(v):
    if isinstance(v, bytes):
        return v.decode("utf-8", "replace")
    if isinstance(v, np.ndarray) and v.shape == ():
        return _text(v[()])
    return v


def open_file(path, swmr=True):
    """An h5py.File opened the way the layout says (SWMR reader when possible)."""
    _require_h5py()
    try:
        return h5py.File(path, "r", libver="latest", swmr=swmr)
    except OSError:
        if swmr:
            return h5py.File(path, "r")
        raise


class Recording:
    """A tissued recording (format "tissued-recording")."""

    def __init__(self, path, swmr=True):
        self.path = path
        self.f = open_file(path, swmr=swmr)
        prov = self.f.get("provenance")
        fmt = _text(prov.attrs.get("format")) if prov is not None else None
        if fmt != "tissued-recording":
            name = fmt or "not a tissued file"
            self.f.close()
            raise ValueError("%s is not a tissued recording (%s)" % (path, name))
        self.replicas = int(prov.attrs.get("replicas", 1))
        self.layout_version = _text(prov.attrs.get("layout_version"))
        if self.layout_version and self.layout_version.split(".")[0] != "1":
            self.f.close()
            raise ValueError("%s: layout version %s not supported (1.x)" % (path, self.layout_version))

    def close(self):
        self.f.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def refresh(self):
        """See rows a live writer added since opening (SWMR)."""
        def visit(_, obj):
            if isinstance(obj, h5py.Dataset):
                try:
                    obj.refresh()
                except Exception:
                    pass
        self.f.visititems(visit)

    # ---- metadata ----

    @property
    def parameters(self):
        """The /parameters attributes (the parameters at the start) as a dict."""
        out = {}
        for k, v in self.f["parameters"].attrs.items():
            v = _text(v)
            out[k] = v.tolist() if isinstance(v, np.ndarray) else (v.item() if hasattr(v, "item") else v)
        return out

    @property
    def replica_seeds(self):
        """Each replica's seed (replica r alone is the single run with tissue.seed = seeds[r])."""
        prov = self.f["provenance"]
        if self.replicas == 1:
            return np.array([prov.attrs["seed"]], dtype=np.uint64)
        return prov["replica_seeds"][()]

    @property
    def scene(self):
        """The canonical scene the run came from (a dict)."""
        return json.loads(_text(self.f["provenance/scene_json"][()]))

    @property
    def parameter_log(self):
        """Rows (step, time, source, every parameter) as a list of dicts."""
        rows = self.f["provenance/parameter_log"][()]
        return [{k: _text(r[k]) if isinstance(r[k], bytes) else r[k].item() for k in rows.dtype.names}
                for r in rows]

    # ---- observables ----

    def _check_replica(self, replica):
        if not 0 <= replica < self.replicas:
            raise IndexError("replica %d out of range: the recording holds %d (0 to %d)"
                             % (replica, self.replicas, self.replicas - 1))

    def observables(self, names=None, replica=None):
        """Time series as numpy arrays: step, time and each observable (default: all),
        cut to the common shortest length. Keys are the layout's names (stress_xy, ...)
        plus aliases sxx/sxy/syy matching the live stream's.

        An ensemble (R > 1): each observable is the ensemble mean, and `<name>_se` its
        standard error (std(ddof=1)/sqrt(R)); replica=r gives replica r's own series
        instead (as its single run records them; no _se)."""
        g = self.f["observables"]
        names = list(names) if names is not None else list(g.keys())
        ens = self.replicas > 1
        if replica is not None:
            self._check_replica(replica)
        lengths = []
        for k in names:
            for ds in ("step", "time", "value", "se", "replicas"):
                if ds in g[k]:
                    lengths.append(g[k][ds].shape[0])
        n = min(lengths)
        first = g[names[0]]
        out = {"step": first["step"][:n], "time": first["time"][:n]}
        for k in names:
            per = ens and "replicas" in g[k]
            if per and replica is not None:
                out[k] = g[k]["replicas"][:n, replica]
            else:
                out[k] = g[k]["value"][:n]
                if per:
                    out[k + "_se"] = g[k]["se"][:n]
        for alias, k in (("sxx", "stress_xx"), ("sxy", "stress_xy"), ("syy", "stress_yy")):
            for suffix in ("", "_se"):
                if k + suffix in out:
                    out[alias + suffix] = out[k + suffix]
        return out

    def per_replica(self, name):
        """An observable of every replica: an array [n, R] (R = 1: the series as a column)."""
        g = self.f["observables"][name]
        if "replicas" in g:
            n = min(g["step"].shape[0], g["replicas"].shape[0])
            return g["replicas"][:n]
        if self.replicas > 1:
            raise KeyError("%s is common to every replica (no per-replica values)" % name)
        n = min(g["step"].shape[0], g["value"].shape[0])
        return g["value"][:n][:, None]

    # ---- plots ----

    def run(self, label=None):
        """The time series as a tissued_client.plot.Run: numpy arrays (step, time, strain,
        sxx, sxy, syy, t1_count, ...) and the parameters that stay the same over the run."""
        import os
        from .plot import Run
        series = self.observables()
        params = dict(self.parameters)
        try:
            log = self.parameter_log
        except KeyError:
            log = []
        for k in list(params):  # a parameter the protocol or a client changed is not one value
            if any(k in r and r[k] != params[k] for r in log):
                del params[k]
        return Run(series, params, label or os.path.basename(self.path))

    def plot(self, x="strain", title=None, fig=None):
        """sxy, N1 = sxx - syy and the T1 rate against strain (or time), with the run's
        parameters in the title: a matplotlib Figure (tissued_client.plot.plot_runs)."""
        from .plot import plot_runs
        return plot_runs([self.run()], x=x, title=title, fig=fig)

    # ---- snapshots ----

    def _frames(self, replica):
        """The group holding replica r's frames (/ for a single run, replicas/<r>/)."""
        self._check_replica(replica)
        return self.f if self.replicas == 1 else self.f["replicas/%d" % replica]

    def frames(self, replica=0):
        """The number of snapshot frames (of replica r)."""
        f = self._frames(replica)
        t = f["tissue"]
        return min(t["cells/start"].shape[0], t["cells/count"].shape[0], t["cells/offsets"].shape[0],
                   f["particles/vertices/position/value"].shape[0],
                   t["lees_edwards/offset"].shape[0])

    @property
    def n_frames(self):
        return self.frames(0)

    def snapshot(self, k=-1, replica=0):
        """Frame k (negative counts from the end) of replica r as a Snapshot (source "hdf5")."""
        n = self.frames(replica)
        if n == 0:
            raise IndexError("%s has no snapshot frames (observe.snapshot_every = 0?)" % self.path)
        if k < 0:
            k += n
        if not 0 <= k < n:
            raise IndexError("frame %d out of range (%d frames)" % (k, n))
        f = self._frames(replica)
        t = f["tissue"]
        Lx, Ly = (float(x) for x in f["particles/vertices/box"].attrs["edges"])
        pos = f["particles/vertices/position/value"][k]
        s0 = int(t["cells/start"][k])
        flat = t["cells/indices"][s0:s0 + int(t["cells/count"][k])]
        offsets = t["cells/offsets"][k]
        cells = f["particles/cells"]
        fields = {name: cells[name]["value"][k] for name in CELL_FIELDS if name in cells}
        ctype = cells["type"]["value"][k]
        step = int(f["particles/vertices/position/step"][k])
        time = float(f["particles/vertices/position/time"][k])
        params = self._params_at(step)
        t1 = None
        try:
            obs = self.f["observables/t1_count"]
            steps = obs["step"][:]
            hit = np.nonzero(steps == step)[0]
            if len(hit):
                t1 = int(obs["replicas"][hit[0], replica] if self.replicas > 1
                         else obs["value"][hit[0]])
        except KeyError:
            pass
        return Snapshot(step=step, time=time, strain=float(t["lees_edwards/strain"][k]),
                        offset=float(t["lees_edwards/offset"][k]), Lx=Lx, Ly=Ly, positions=pos,
                        cell_offsets=offsets, cell_indices=flat, cell_type=ctype, t1_count=t1,
                        params=params, source="hdf5", **fields)

    def snapshots(self, replica=0):
        """Every frame (of replica r) in order, as Snapshots."""
        for k in range(self.frames(replica)):
            yield self.snapshot(k, replica)

    def _params_at(self, step):
        try:
            rows = self.parameter_log
        except KeyError:
            return None
        cur = None
        for r in rows:
            if r["step"] <= step:
                cur = r
        if cur is None:
            return None
        return {k: v for k, v in cur.items() if k not in ("step", "time", "source")}


def read_snapshot(path, frame=-1, replica=0):
    """One frame of a recording (default: the last; of replica r) as a Snapshot."""
    with Recording(path) as rec:
        return rec.snapshot(frame, replica)


def checkpoint_replicas(path):
    """How many replicas a checkpoint holds (1: a single run)."""
    f = open_file(path, swmr=False)
    try:
        return int(f["checkpoint"].attrs.get("replicas", 1))
    finally:
        f.close()


def read_checkpoint(path, replica=0):
    """The state in a checkpoint (format "tissued-checkpoint"; of replica r for an
    ensemble's) as a Snapshot.

    A checkpoint holds positions, polygons, A0, polarity and types; area,
    perimeter, P0 (= p0 sqrt(A0)), tension and pressure are computed here from
    the geometry and the checkpoint's parameters, as the engine defines them.
    """
    f = open_file(path, swmr=False)
    try:
        ck = f.get("checkpoint")
        fmt = _text(ck.attrs.get("format")) if ck is not None else None
        if fmt != "tissued-checkpoint":
            raise ValueError("%s is not a tissued checkpoint" % path)
        R = int(ck.attrs.get("replicas", 1))
        if not 0 <= replica < R:
            raise IndexError("replica %d out of range: the checkpoint holds %d" % (replica, R))
        st = ck["state"] if R == 1 else ck["replicas/%d" % replica]
        a = st.attrs
        par = st["params"][()]
        params = {k: (par[k].item() if hasattr(par[k], "item") else par[k]) for k in par.dtype.names}
        Lx, Ly, gamma = float(a["Lx"]), float(a["Ly"]), float(a["gamma"])
        snap = Snapshot(step=int(a["step"]), time=float(a["time"]), strain=gamma,
                        offset=(gamma * Ly) % Lx, Lx=Lx, Ly=Ly, t1_count=int(a["t1_count"]),
                        positions=np.column_stack([st["x"][()], st["y"][()]]),
                        cell_offsets=st["cell_offsets"][()], cell_indices=st["cell_indices"][()],
                        cell_type=st["cell_type"][()], A0=st["A0"][()], polarity=st["theta"][()],
                        params=params, source="hdf5")
    finally:
        f.close()
    polys = snap.polygons()
    area = np.array([0.5 * np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1])
                     for p in polys])
    perim = np.array([np.sum(np.hypot(*(np.roll(p, -1, axis=0) - p).T)) for p in polys])
    snap.area, snap.perimeter = area, perim
    snap.P0 = params["p0"] * np.sqrt(snap.A0)
    snap.tension = params["kP"] * (perim - snap.P0)
    snap.pressure = -params["kA"] * (area - snap.A0)
    return snap
