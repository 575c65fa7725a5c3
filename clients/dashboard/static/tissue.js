// tissue.js: decode a snapshot frame from the gateway and draw the tissue on a canvas.
//
// Cells are coloured by type or by shape index P/sqrt(A); every edge is as wide as the
// tension it carries, T_a + T_b (the sum of kP (P - P0) of the two cells sharing it), as in
// the paper's force-chain pictures. Periodic Lees-Edwards box: each cell is unwrapped
// (consecutive vertices joined by their minimum image) and drawn whole with its centroid in
// the box, so no cell is ever torn; "periodic images" draws the 3x3 images clipped to the box.
"use strict";

const TYPE_COLOURS = ["#9ecae1", "#fdae6b"];  // small, large (as tissued_client.draw)
const VIRIDIS = [[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]];

function viridis(t) {
  t = Math.min(1, Math.max(0, t)) * (VIRIDIS.length - 1);
  const i = Math.min(VIRIDIS.length - 2, Math.floor(t)), f = t - i, a = VIRIDIS[i], b = VIRIDIS[i + 1];
  return "rgb(" + a.map((v, k) => Math.round(v + f * (b[k] - v))).join(",") + ")";
}

// The gateway's frame: u32 header length, JSON header (padded to 4 bytes), then
// f32 positions [2 nv], i32 cell_offsets [nc+1], i32 cell_indices [ne], f32 area,
// perimeter, tension [nc], u8 cell_type [nc] (little-endian, as typed arrays on x86/ARM).
function decodeFrame(buf) {
  const hlen = new DataView(buf).getUint32(0, true);
  const head = JSON.parse(new TextDecoder().decode(new Uint8Array(buf, 4, hlen)));
  let off = 4 + hlen;
  const take = (T, n) => { const a = new T(buf, off, n); off += n * T.BYTES_PER_ELEMENT; return a; };
  const nc = head.n_cells, nv = head.n_vertices;
  return {
    head, pos: take(Float32Array, 2 * nv), offsets: take(Int32Array, nc + 1),
    indices: take(Int32Array, head.n_entries), area: take(Float32Array, nc),
    perimeter: take(Float32Array, nc), tension: take(Float32Array, nc), type: take(Uint8Array, nc),
  };
}

// Every cell unwrapped and placed with its centroid inside [0, Lx) x [0, Ly): cell c's
// vertices are xy[2k], xy[2k + 1] for k in [offsets[c], offsets[c + 1]) (xy is reused from
// frame to frame when it is large enough: no allocation per cell or per frame).
function unwrapCells(f, xy) {
  const {Lx, Ly, offset} = f.head, pos = f.pos, idx = f.indices, off = f.offsets;
  if (!xy || xy.length < 2 * idx.length) xy = new Float64Array(2 * idx.length);
  for (let c = 0; c + 1 < off.length; c++) {
    const a = off[c], b = off[c + 1];
    let x = pos[2 * idx[a]], y = pos[2 * idx[a] + 1], cx = 0, cy = 0;
    for (let k = a; k < b; k++) {
      if (k > a) {
        const v = idx[k], u = idx[k - 1];
        let dx = pos[2 * v] - pos[2 * u], dy = pos[2 * v + 1] - pos[2 * u + 1];
        const ky = Math.round(dy / Ly);
        dy -= ky * Ly;
        dx -= ky * offset;
        dx -= Math.round(dx / Lx) * Lx;
        x += dx; y += dy;
      }
      xy[2 * k] = x; xy[2 * k + 1] = y;
      cx += x; cy += y;
    }
    cx /= b - a; cy /= b - a;
    const ky = Math.floor(cy / Ly);
    let sx = -ky * offset;
    sx -= Math.floor((cx + sx) / Lx) * Lx;
    for (let k = a; k < b; k++) { xy[2 * k] += sx; xy[2 * k + 1] -= ky * Ly; }
  }
  return xy;
}

// Tension of every edge, T_a + T_b, keyed by its vertex pair.
function edgeTensions(f) {
  const nv = f.head.n_vertices, t = new Map();
  for (let c = 0; c + 1 < f.offsets.length; c++) {
    const a = f.offsets[c], b = f.offsets[c + 1];
    for (let k = a; k < b; k++) {
      const u = f.indices[k], v = f.indices[k + 1 < b ? k + 1 : a];
      const key = Math.min(u, v) * nv + Math.max(u, v);
      t.set(key, (t.get(key) || 0) + f.tension[c]);
    }
  }
  return t;
}

const SHAPE_LEVELS = 32;  // shape index colours: viridis in this many steps (one fill each)
const VIRIDIS_LEVELS = Array.from({length: SHAPE_LEVELS}, (_, i) => viridis(i / (SHAPE_LEVELS - 1)));
const VIRIDIS_BAR = Array.from({length: 60}, (_, i) => viridis(i / 59));  // the legend's colour bar

class TissueView {
  constructor(canvas) {
    this.canvas = canvas;
    // opaque: the compositor copies the canvas instead of blending it (Viz 0.5-1.3 ms less a
    // frame in software); an opaque canvas starts black, so white until the first frame
    this.ctx = canvas.getContext("2d", {alpha: false});
    this.ctx.fillStyle = "#fff";
    this.ctx.fillRect(0, 0, canvas.width, canvas.height);
    this.colourBy = "type";
    this.showTension = true;
    this.tile = false;
    this.pad = 0;          // world margin around the box, grown as needed (no jitter)
    this.frame = null;
    // what the last draw did, for the status line and the tests
    this.stats = {frames: 0, cellsDrawn: 0, maxExtent: 0, step: null, nCells: 0};
  }

  // Each edge once (the two cells sharing it draw it at the same place, unless they lie in
  // different images, then at both), in BINS width classes: one stroke per class, one fill
  // per colour, so a frame is a handful of paths whatever the number of cells.
  draw(f) {
    if (f) this.frame = f;
    f = this.frame;
    if (!f) return;
    const ctx = this.ctx, W = this.canvas.width, H = this.canvas.height;
    const {Lx, Ly, offset} = f.head, nv = f.head.n_vertices, off = f.offsets, idx = f.indices;
    const xy = this.xy = unwrapCells(f, this.xy), nc = off.length - 1;
    let maxExtent = 0, bx0 = 0, bx1 = Lx, by0 = 0, by1 = Ly;
    for (let c = 0; c < nc; c++) {
      let x0 = Infinity, x1 = -Infinity, y0 = Infinity, y1 = -Infinity;
      for (let k = off[c]; k < off[c + 1]; k++) {
        const x = xy[2 * k], y = xy[2 * k + 1];
        if (x < x0) x0 = x;
        if (x > x1) x1 = x;
        if (y < y0) y0 = y;
        if (y > y1) y1 = y;
      }
      maxExtent = Math.max(maxExtent, (x1 - x0) / Lx, (y1 - y0) / Ly);
      bx0 = Math.min(bx0, x0); bx1 = Math.max(bx1, x1); by0 = Math.min(by0, y0); by1 = Math.max(by1, y1);
    }
    const need = this.tile ? 0 : Math.max(-bx0, bx1 - Lx, -by0, by1 - Ly);
    this.pad = Math.max(this.pad, need, 0.06 * Math.max(Lx, Ly));
    const pad = this.pad, top = 18;
    const s = Math.min((W - 8) / (Lx + 2 * pad), (H - 8 - top) / (Ly + 2 * pad));
    const ox = (W - s * Lx) / 2, oy = top + (H - top - s * Ly) / 2;

    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.fillStyle = "#fff";
    ctx.fillRect(0, 0, W, H);

    // cell colours: a level per cell, one path per level
    if (!this.level || this.level.length < nc) this.level = new Uint8Array(nc);
    const level = this.level;
    let lo = Infinity, hi = -Infinity, colours;
    if (this.colourBy === "shape") {
      for (let c = 0; c < nc; c++) {
        const q = f.perimeter[c] / Math.sqrt(f.area[c]);
        if (q < lo) lo = q;
        if (q > hi) hi = q;
      }
      for (let c = 0; c < nc; c++) {
        const t = hi > lo ? (f.perimeter[c] / Math.sqrt(f.area[c]) - lo) / (hi - lo) : 0.5;
        level[c] = Math.min(SHAPE_LEVELS - 1, Math.max(0, Math.round(t * (SHAPE_LEVELS - 1))));
      }
      colours = VIRIDIS_LEVELS;
    } else {
      for (let c = 0; c < nc; c++) level[c] = f.type[c] & 1;
      colours = TYPE_COLOURS;
    }
    const images = [];
    for (const ky of this.tile ? [-1, 0, 1] : [0])
      for (const kx of this.tile ? [-1, 0, 1] : [0]) images.push(kx * Lx + ky * offset, ky * Ly);
    // the world-to-canvas map, with y up, in the context's transform (the paths are built in
    // world coordinates; line widths are set in pixels, so they are divided by s)
    ctx.save();
    if (this.tile) { ctx.beginPath(); ctx.rect(ox, oy, s * Lx, s * Ly); ctx.clip(); }
    ctx.setTransform(s, 0, 0, -s, ox, oy + s * Ly);
    for (let lv = 0; lv < colours.length; lv++) {
      let any = false;
      ctx.beginPath();
      for (let c = 0; c < nc; c++) {
        if (level[c] !== lv) continue;
        any = true;
        const a = off[c], b = off[c + 1];
        for (let i = 0; i < images.length; i += 2) {
          const dx = images[i], dy = images[i + 1];
          ctx.moveTo(xy[2 * a] + dx, xy[2 * a + 1] + dy);
          for (let k = a + 1; k < b; k++) ctx.lineTo(xy[2 * k] + dx, xy[2 * k + 1] + dy);
          ctx.closePath();
        }
      }
      if (!any) continue;
      ctx.fillStyle = colours[lv];
      ctx.fill();
    }

    // edges, each once where both its cells draw it at the same place; tension T_a + T_b
    const ne = idx.length;
    if (!this.edgeAt || this.edgeAt.length < ne) {
      this.edgeAt = new Int32Array(ne); this.edgeT = new Float64Array(ne); this.edgeBin = new Uint8Array(ne);
      this.edgeOf = new Int32Array(ne);
    }
    const edgeAt = this.edgeAt, edgeT = this.edgeT, edgeBin = this.edgeBin, edgeOf = this.edgeOf;
    const first = this.firstEdge || (this.firstEdge = new Map());
    first.clear();
    const eps = 1e-6 * (Lx + Ly);
    let n = 0;  // edges to draw: edgeAt[i] = the entry k (cell vertex k to the next), edgeOf[i] = its tension slot
    for (let c = 0; c < nc; c++) {
      const a = off[c], b = off[c + 1];
      for (let k = a; k < b; k++) {
        const k2 = k + 1 < b ? k + 1 : a, u = idx[k], v = idx[k2];
        const key = u < v ? u * nv + v : v * nv + u, j = first.get(key);
        if (j === undefined) {
          first.set(key, n); edgeAt[n] = k; edgeOf[n] = n; edgeT[n] = f.tension[c]; n++;
          continue;
        }
        edgeT[j] += f.tension[c];
        // the same edge from the other cell: drawn again only if it lies elsewhere (another image)
        const kj = edgeAt[j], x0 = xy[2 * kj], y0 = xy[2 * kj + 1];
        if (Math.abs(x0 - xy[2 * k2]) + Math.abs(y0 - xy[2 * k2 + 1]) > eps &&
            Math.abs(x0 - xy[2 * k]) + Math.abs(y0 - xy[2 * k + 1]) > eps) {
          edgeAt[n] = k; edgeOf[n] = j; n++;
        }
      }
    }
    // the other end of each edge: the next entry of its cell (found from the cell offsets)
    if (!this.nextOf || this.nextOf.length < ne) this.nextOf = new Int32Array(ne);
    const nextOf = this.nextOf;
    for (let c = 0; c < nc; c++) {
      const a = off[c], b = off[c + 1];
      for (let k = a; k < b; k++) nextOf[k] = k + 1 < b ? k + 1 : a;
    }
    const BINS = 8, maxW = Math.max(2, 0.14 * s), minW = 0.6;
    let tmax = 0;
    if (this.showTension) for (let i = 0; i < n; i++) if (edgeOf[i] === i && edgeT[i] > tmax) tmax = edgeT[i];
    const graded = this.showTension && tmax > 0;
    for (let i = 0; i < n; i++)
      edgeBin[i] = graded ? Math.min(BINS - 1, Math.max(0, Math.round((BINS - 1) * edgeT[edgeOf[i]] / tmax))) : 0;
    ctx.strokeStyle = "#202020";
    ctx.lineCap = "round";
    for (let bin = 0; bin < BINS; bin++) {
      let any = false;
      ctx.beginPath();
      for (let i = 0; i < n; i++) {
        if (edgeBin[i] !== bin) continue;
        any = true;
        const k = edgeAt[i], k2 = nextOf[k];
        for (let m = 0; m < images.length; m += 2) {
          const dx = images[m], dy = images[m + 1];
          ctx.moveTo(xy[2 * k] + dx, xy[2 * k + 1] + dy);
          ctx.lineTo(xy[2 * k2] + dx, xy[2 * k2 + 1] + dy);
        }
      }
      if (!any) continue;
      ctx.lineWidth = (graded ? Math.max(minW, maxW * bin / (BINS - 1)) : 1) / s;
      ctx.stroke();
    }
    ctx.restore();
    const X = x => ox + s * x, Y = y => oy + s * (Ly - y);
    this.edgesDrawn = n;

    // the box, and the Lees-Edwards offset: the image above is shifted by +offset in x
    ctx.setLineDash([5, 4]);
    ctx.strokeStyle = "#555";
    ctx.lineWidth = 1;
    ctx.strokeRect(X(0), Y(Ly), s * Lx, s * Ly);
    ctx.setLineDash([]);
    const shift = ((offset % Lx) + Lx) % Lx, ay = Y(Ly) - 0.5 * Math.min(s * pad, 18) - 2;
    ctx.strokeStyle = ctx.fillStyle = "#b71c1c";
    ctx.lineWidth = 2;
    ctx.beginPath(); ctx.moveTo(X(0), ay); ctx.lineTo(X(shift), ay); ctx.stroke();
    ctx.beginPath(); ctx.moveTo(X(shift), ay - 5); ctx.lineTo(X(shift), Y(Ly)); ctx.stroke();
    ctx.beginPath(); ctx.moveTo(X(shift), ay); ctx.lineTo(X(shift) - 6, ay - 4); ctx.lineTo(X(shift) - 6, ay + 4);
    ctx.fill();
    ctx.font = "12px sans-serif";
    ctx.textAlign = "left";
    ctx.fillText("Lees-Edwards offset " + offset.toFixed(3) + "  (box " + Lx.toFixed(2) + " x " +
                 Ly.toFixed(2) + ")", 6, 13);
    if (this.colourBy === "shape" && hi >= lo) {
      for (let i = 0; i < 60; i++) { ctx.fillStyle = VIRIDIS_BAR[i]; ctx.fillRect(W - 150 + 2 * i, 4, 2, 10); }
      ctx.fillStyle = "#333";
      ctx.textAlign = "right";
      ctx.fillText(lo.toFixed(2), W - 153, 13);
      ctx.textAlign = "left";
      ctx.fillText(hi.toFixed(2), W - 28, 13);
    }
    this.stats.frames++;
    Object.assign(this.stats, {cellsDrawn: nc, maxExtent, step: f.head.step, nCells: f.head.n_cells,
                               seq: f.head.seq, maxTension: tmax, edgesDrawn: n});
  }
}
