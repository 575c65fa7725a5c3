"""Snapshot: one configuration of the tissue as numpy arrays.

The same object comes from three sources, so analysis code does not care
where the data came from:
  - ``Snapshot.from_reply``: the ``snapshot`` command's JSON result;
  - ``Snapshot.from_frames``: a ``snapshot`` stream message (JSON header +
    little-endian binary frames);
  - ``tissued_client.h5.read_snapshot``: a frame of an HDF5 recording.

Geometry conventions (engine.h): vertices live in [0, Lx) x [0, Ly); the
box is sheared Lees-Edwards style, so the image of a point one box above is
shifted by +offset in x (offset = strain*Ly mod Lx). Cells list their
vertices counter-clockwise. ``polygons()`` unwraps every cell across the
periodic boundaries so that no cell is torn, and places it with its centroid
inside the box.
"""
import math

import numpy as np

CELL_ARRAYS = ("area", "perimeter", "A0", "P0", "tension", "pressure", "polarity")


class Snapshot:
    """One tissue configuration.

    Attributes (numpy arrays unless noted):
        step, time, strain, offset, Lx, Ly, t1_count: scalars;
        positions: (n_vertices, 2) float64 vertex positions (x = positions[:, 0]);
        cell_offsets: (n_cells + 1,) int, cell_indices: (n_entries,) int — the
            cells' CCW vertex lists in CSR form (cell i is
            cell_indices[cell_offsets[i]:cell_offsets[i+1]]);
        area, perimeter, A0, P0, tension (kP (P - P0)), pressure (-kA (A - A0)),
            polarity (angle theta): (n_cells,) float64;
        cell_type: (n_cells,) uint8, 0 small, 1 large;
        params: dict of the parameters in force (None when the source lacks them);
        seq: the stream sequence number (None unless from the stream);
        source: "reply", "stream" or "hdf5".
    """

    def __init__(self, *, step, time, strain, offset, Lx, Ly, positions, cell_offsets,
                 cell_indices, cell_type, t1_count=None, params=None, seq=None, source=None,
                 sequences=None, **cell_fields):
        self.step = int(step)
        self.time = float(time)
        self.strain = float(strain)
        self.offset = float(offset)
        self.Lx = float(Lx)
        self.Ly = float(Ly)
        self.t1_count = None if t1_count is None else int(t1_count)
        self.positions = np.ascontiguousarray(positions, dtype=np.float64).reshape(-1, 2)
        self.cell_offsets = np.asarray(cell_offsets, dtype=np.int64)
        self.cell_indices = np.asarray(cell_indices, dtype=np.int64)
        self.cell_type = np.asarray(cell_type, dtype=np.uint8)
        for name in CELL_ARRAYS:
            val = cell_fields.pop(name, None)
            setattr(self, name, None if val is None else np.asarray(val, dtype=np.float64))
        if cell_fields:
            raise TypeError("unknown snapshot fields: %s" % ", ".join(sorted(cell_fields)))
        self.params = params
        self.seq = seq
        self.source = source
        self.sequences = sequences
        self._check()

    # ---- construction ----

    @classmethod
    def from_reply(cls, r):
        """From the result of the ``snapshot`` command (with arrays)."""
        if "x" not in r:
            raise ValueError("this snapshot reply has no arrays (asked with arrays=False)")
        pos = np.column_stack([np.asarray(r["x"], dtype=np.float64),
                               np.asarray(r["y"], dtype=np.float64)])
        return cls(step=r["step"], time=r["time"], strain=r["strain"], offset=r["offset"],
                   Lx=r["box"]["Lx"], Ly=r["box"]["Ly"], t1_count=r.get("t1_count"),
                   positions=pos, cell_offsets=r["cell_offsets"], cell_indices=r["cell_indices"],
                   cell_type=r["cell_type"], params=r.get("params"), source="reply",
                   sequences=r.get("sequences"),
                   **{k: r[k] for k in CELL_ARRAYS if k in r})

    @classmethod
    def from_frames(cls, header, frames):
        """From a ``snapshot`` stream message: its JSON header and binary frames."""
        descs = header.get("frames", [])
        if len(descs) != len(frames):
            raise ValueError("snapshot header names %d frames, %d arrived" % (len(descs), len(frames)))
        arrays = {}
        for d, buf in zip(descs, frames):
            shape = tuple(int(s) for s in d["shape"])
            dt = np.dtype(d["dtype"])
            expect = math.prod(shape) * dt.itemsize  # (np.prod: 20 us a call, most of a 100-cell message)
            if len(buf) != expect:
                raise ValueError("frame %s: %d bytes, expected %d" % (d["name"], len(buf), expect))
            arrays[d["name"]] = np.frombuffer(buf, dtype=dt).reshape(shape).copy()
        missing = [k for k in ("positions", "cell_offsets", "cell_indices", "cell_type") if k not in arrays]
        if missing:
            raise ValueError("snapshot message lacks frames: %s" % ", ".join(missing))
        return cls(step=header["step"], time=header["time"], strain=header["strain"],
                   offset=header["offset"], Lx=header["box"]["Lx"], Ly=header["box"]["Ly"],
                   t1_count=header.get("t1_count"), positions=arrays["positions"],
                   cell_offsets=arrays["cell_offsets"], cell_indices=arrays["cell_indices"],
                   cell_type=arrays["cell_type"], seq=header.get("seq"), source="stream",
                   **{k: arrays[k] for k in CELL_ARRAYS if k in arrays})

    def _check(self):
        nc, nv = self.n_cells, self.n_vertices
        if self.cell_offsets.ndim != 1 or nc < 0 or self.cell_offsets[0] != 0 \
                or self.cell_offsets[-1] != len(self.cell_indices) \
                or np.any(np.diff(self.cell_offsets) < 3):
            raise ValueError("inconsistent cell_offsets")
        if len(self.cell_indices) and (self.cell_indices.min() < 0 or self.cell_indices.max() >= nv):
            raise ValueError("cell_indices out of range")
        for name in CELL_ARRAYS + ("cell_type",):
            a = getattr(self, name)
            if a is not None and a.shape != (nc,):
                raise ValueError("%s has shape %s, expected (%d,)" % (name, a.shape, nc))

    # ---- plain accessors ----

    @property
    def n_cells(self):
        return len(self.cell_offsets) - 1

    @property
    def n_vertices(self):
        return len(self.positions)

    @property
    def x(self):
        return self.positions[:, 0]

    @property
    def y(self):
        return self.positions[:, 1]

    @property
    def shape_index(self):
        """Per-cell shape index P / sqrt(A)."""
        return self.perimeter / np.sqrt(self.area)

    def cell_vertices(self, i):
        """Vertex indices of cell i, counter-clockwise."""
        return self.cell_indices[self.cell_offsets[i]:self.cell_offsets[i + 1]]

    def plot(self, ax=None, color_by="type", tension=True, tension_max=None, title=None, **kw):
        """Draw the tissue on a matplotlib Axes (a new figure when ax is None): cells coloured
        by type or shape index (color_by="shape"), edges as wide as their tension (a fixed
        scale with tension_max). Returns the Axes; the draw_tissue summary is ax.tissue_info."""
        from .draw import draw_tissue
        if ax is None:
            import matplotlib.pyplot as plt
            _, ax = plt.subplots(figsize=(6, 6 * self.Ly / self.Lx), dpi=100)
        info = draw_tissue(ax, self, color_by=color_by, tension=tension, tension_max=tension_max, **kw)
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title(title if title is not None else
                     "step %d, strain %.4g, %d cells" % (self.step, self.strain, self.n_cells), fontsize=9)
        ax.tissue_info = info
        return ax

    def __repr__(self):
        return "<Snapshot step=%d time=%g strain=%g cells=%d vertices=%d source=%s>" % (
            self.step, self.time, self.strain, self.n_cells, self.n_vertices, self.source)

    # ---- geometry ----

    def min_image(self, dx, dy):
        """Lees-Edwards minimum image of displacement arrays (dx, dy)."""
        dx = np.array(dx, dtype=np.float64, copy=True)
        dy = np.array(dy, dtype=np.float64, copy=True)
        k = np.round(dy / self.Ly)
        dy -= k * self.Ly
        dx -= k * self.offset
        dx -= np.round(dx / self.Lx) * self.Lx
        return dx, dy

    def polygons(self):
        """Every cell as an (k, 2) array of CCW vertex coordinates, unwrapped.

        Consecutive vertices are joined by their minimum-image displacement, so
        a cell is never torn across the box; each polygon is then translated by a
        lattice vector so that its centroid lies inside [0, Lx) x [0, Ly).
        """
        out = []
        pos = self.positions
        for i in range(self.n_cells):
            idx = self.cell_vertices(i)
            p = pos[idx]
            d = np.diff(p, axis=0)
            dx, dy = self.min_image(d[:, 0], d[:, 1])
            poly = np.empty_like(p)
            poly[0] = p[0]
            poly[1:, 0] = p[0, 0] + np.cumsum(dx)
            poly[1:, 1] = p[0, 1] + np.cumsum(dy)
            cx, cy = poly.mean(axis=0)
            k = np.floor(cy / self.Ly)
            sx = -k * self.offset
            sy = -k * self.Ly
            cx2 = cx + sx
            sx -= np.floor(cx2 / self.Lx) * self.Lx
            poly[:, 0] += sx
            poly[:, 1] += sy
            out.append(poly)
        return out

    def edges(self):
        """Unique edges: (vertex pairs (E, 2), the two cells (E, 2), edge tension (E,)).

        The tension an edge carries is the sum of the tensions of the two cells
        that share it, T_alpha + T_beta with T = kP (P - P0) (docs/MODEL.md).
        """
        a = self.cell_indices
        starts = self.cell_offsets[:-1]
        lengths = np.diff(self.cell_offsets)
        nxt = np.arange(len(a)) + 1
        nxt[self.cell_offsets[1:] - 1] = starts  # the last vertex of a cell joins its first
        b = a[nxt]
        cell = np.repeat(np.arange(self.n_cells), lengths)
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        key = lo * self.n_vertices + hi
        uniq, inv = np.unique(key, return_inverse=True)
        pairs = np.column_stack([uniq // self.n_vertices, uniq % self.n_vertices])
        cells = np.full((len(uniq), 2), -1, dtype=np.int64)
        order = np.argsort(inv, kind="stable")
        inv_sorted = inv[order]
        first = np.r_[True, inv_sorted[1:] != inv_sorted[:-1]]
        cells[inv_sorted[first], 0] = cell[order][first]
        cells[inv_sorted[~first], 1] = cell[order][~first]
        tension = None
        if self.tension is not None:
            t = self.tension
            tension = t[cells[:, 0]] + np.where(cells[:, 1] >= 0, t[np.maximum(cells[:, 1], 0)], 0.0)
        return pairs, cells, tension

    def cell_edge_tensions(self):
        """Per cell, the tension of each of its edges (vertex k to k+1), as a list of arrays."""
        pairs, _, tension = self.edges()
        key = pairs[:, 0] * self.n_vertices + pairs[:, 1]
        out = []
        for i in range(self.n_cells):
            v = self.cell_vertices(i)
            w = np.roll(v, -1)
            k = np.minimum(v, w) * self.n_vertices + np.maximum(v, w)
            out.append(tension[np.searchsorted(key, k)])
        return out
