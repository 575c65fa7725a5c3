"""Draw a Snapshot with matplotlib: cells as polygons, edges as tension lines.

The paper's force-chain pictures (Fig. 4d-e): every edge is drawn with a
width proportional to the tensile stress it carries, T_alpha + T_beta (the sum
of the tensions kP (P - P0) of the two cells sharing it; edges under
compression, T <= 0, get the thinnest line). Cells are coloured by type
(small / large) or by shape index P / sqrt(A).

Periodic boundaries: each cell is unwrapped (Snapshot.polygons) and drawn
whole with its centroid inside the box, so no cell is ever torn across the
box; the box is drawn as a dashed outline. With tile=True each cell is also
drawn at its periodic (Lees-Edwards) images and everything is clipped to the
box, which gives a seamless picture of the periodic tissue.
"""
import numpy as np

TYPE_COLOURS = ("#9ecae1", "#fdae6b")  # small, large


def _images(snap, poly):
    """The polygon and its 8 neighbouring periodic images (Lees-Edwards shifted)."""
    out = []
    for ky in (-1, 0, 1):
        for kx in (-1, 0, 1):
            shift = np.array([kx * snap.Lx + ky * snap.offset, ky * snap.Ly])
            out.append(poly + shift)
    return out


def lighten(rgba, amount):
    """A colour mixed with white (amount 0: unchanged, 1: white), alpha kept."""
    r, g, b, a = rgba
    return (r + (1 - r) * amount, g + (1 - g) * amount, b + (1 - b) * amount, a)


def draw_tissue(ax, snap, color_by="type", tension=True, tile=False, max_width=4.0, min_width=0.3,
                cmap="viridis", edge_color="#202020", clim=None, show_box=True, tension_max=None,
                face_lighten=None):
    """Draw snap on a matplotlib Axes. Returns a dict: n_polygons (cells drawn, not
    counting images), n_drawn (patches including images), mappable (for a colorbar or
    None), max_tension (the largest edge tension in this snapshot), tension_scale (the
    tension drawn max_width wide: tension_max when given, so that frames compare, else
    max_tension; larger tensions are drawn max_width wide too).

    Shape colouring mixes the colour map with white (face_lighten, default 0.45) so the
    dark tension lines of the force chains stay visible on every cell; the colorbar shows
    the same lightened colours."""
    from matplotlib.collections import LineCollection, PolyCollection
    from matplotlib.patches import Rectangle

    polys = snap.polygons()
    if color_by == "shape":
        values = snap.shape_index
        import matplotlib.cm as cm
        import matplotlib.colors as mcolors
        lo, hi = clim if clim else (float(np.min(values)), float(np.max(values)))
        if hi <= lo:
            hi = lo + 1e-6
        norm = mcolors.Normalize(lo, hi)
        import matplotlib
        base = matplotlib.colormaps[cmap] if isinstance(cmap, str) else cmap
        amount = 0.45 if face_lighten is None else float(face_lighten)
        cmap_obj = mcolors.ListedColormap([lighten(base(x), amount) for x in np.linspace(0, 1, 256)])
        faces = [cmap_obj(norm(v)) for v in values]
        mappable = cm.ScalarMappable(norm=norm, cmap=cmap_obj)
        mappable.set_array(values)
    elif color_by == "type":
        faces = [TYPE_COLOURS[int(t) & 1] for t in snap.cell_type]
        mappable = None
    else:
        raise ValueError("color_by must be 'type' or 'shape'")

    edge_t = snap.cell_edge_tensions() if (tension and snap.tension is not None) else None
    tmax = 0.0
    if edge_t is not None:
        allt = np.concatenate(edge_t)
        tmax = float(np.max(allt)) if len(allt) else 0.0

    scale = float(tension_max) if tension_max is not None else tmax
    if tension_max is not None and not scale > 0:
        raise ValueError("tension_max must be > 0")

    def widths(t):
        if scale <= 0:
            return np.full(len(t), min_width)
        # proportional to the tension up to the scale; the floor only keeps compressed edges visible
        return np.maximum(min_width, max_width * np.clip(t, 0, scale) / scale)

    clip = None
    if tile:
        clip = Rectangle((0, 0), snap.Lx, snap.Ly, transform=ax.transData)

    drawn = 0
    for i, poly in enumerate(polys):
        copies = _images(snap, poly) if tile else [poly]
        pc = PolyCollection(copies, facecolors=[faces[i]] * len(copies),
                            edgecolors="none" if edge_t is not None else edge_color,
                            linewidths=0.5)
        pc.set_gid("cell-%d" % i)
        if clip is not None:
            pc.set_clip_path(clip)
        ax.add_collection(pc)
        drawn += len(copies)
        if edge_t is not None:
            segs, lws = [], []
            w = widths(edge_t[i])
            nxt = np.roll(poly, -1, axis=0)
            for c in copies:
                d = c - poly[0]
                segs.extend(np.stack([poly + d[0], nxt + d[0]], axis=1))
                lws.extend(w)
            lc = LineCollection(segs, linewidths=lws, colors=edge_color, capstyle="round")
            lc.set_gid("edges-%d" % i)
            if clip is not None:
                lc.set_clip_path(clip)
            ax.add_collection(lc)
    if show_box:
        ax.add_patch(Rectangle((0, 0), snap.Lx, snap.Ly, fill=False, ls="--", lw=0.8, ec="#555555"))
    if tile:
        ax.set_xlim(0, snap.Lx)
        ax.set_ylim(0, snap.Ly)
    else:
        allp = np.vstack(polys)
        pad = 0.02 * max(snap.Lx, snap.Ly)
        ax.set_xlim(min(0, allp[:, 0].min()) - pad, max(snap.Lx, allp[:, 0].max()) + pad)
        ax.set_ylim(min(0, allp[:, 1].min()) - pad, max(snap.Ly, allp[:, 1].max()) + pad)
    ax.set_aspect("equal")
    return {"n_polygons": len(polys), "n_drawn": drawn, "mappable": mappable, "max_tension": tmax,
            "tension_scale": scale}


def tension_legend(ax, scale, max_width=4.0, min_width=0.3, edge_color="#202020", loc="lower right",
                   fractions=(0.25, 0.5, 1.0), saturates=False):
    """A legend of edge widths: what tension T_a + T_b a line of each width carries
    (saturates: the scale is fixed and larger tensions are drawn as wide as it)."""
    from matplotlib.lines import Line2D
    if not scale > 0:
        return None
    handles = [Line2D([], [], color=edge_color, lw=max(min_width, max_width * f),
                      label=("T = %.3g" % (f * scale)) + (" or more" if f == 1.0 and saturates else ""))
               for f in fractions]
    leg = ax.legend(handles=handles, loc=loc, fontsize=7, framealpha=0.85, title="edge tension",
                    title_fontsize=7)
    return leg
