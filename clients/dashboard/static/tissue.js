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

// Every cell as a flat [x0, y0, x1, y1, ...] array, unwrapped and placed with its centroid
// inside [0, Lx) x [0, Ly).
function unwrapCells(f) {
  const {Lx, Ly, offset} = f.head, pos = f.pos, out = [];
  for (let c = 0; c + 1 < f.offsets.length; c++) {
    const a = f.offsets[c], b = f.offsets[c + 1], p = new Float64Array(2 * (b - a));
    let x = pos[2 * f.indices[a]], y = pos[2 * f.indices[a] + 1], cx = 0, cy = 0;
    for (let k = a; k < b; k++) {
      if (k > a) {
        const v = f.indices[k], u = f.indices[k - 1];
        let dx = pos[2 * v] - pos[2 * u], dy = pos[2 * v + 1] - pos[2 * u + 1];
        const ky = Math.round(dy / Ly);
        dy -= ky * Ly;
        dx -= ky * offset;
        dx -= Math.round(dx / Lx) * Lx;
        x += dx; y += dy;
      }
      p[2 * (k - a)] = x; p[2 * (k - a) + 1] = y;
      cx += x; cy += y;
    }
    cx /= b - a; cy /= b - a;
    const ky = Math.floor(cy / Ly);
    let sx = -ky * offset;
    sx -= Math.floor((cx + sx) / Lx) * Lx;
    for (let k = 0; k < p.length; k += 2) { p[k] += sx; p[k + 1] -= ky * Ly; }
    out.push(p);
  }
  return out;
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

class TissueView {
  constructor(canvas) {
    this.canvas = canvas;
    this.ctx = canvas.getContext("2d");
    this.colourBy = "type";
    this.showTension = true;
    this.tile = false;
    this.pad = 0;          // world margin around the box, grown as needed (no jitter)
    this.frame = null;
    // what the last draw did, for the status line and the tests
    this.stats = {frames: 0, cellsDrawn: 0, maxExtent: 0, step: null, nCells: 0};
  }

  draw(f) {
    if (f) this.frame = f;
    f = this.frame;
    if (!f) return;
    const ctx = this.ctx, W = this.canvas.width, H = this.canvas.height;
    const {Lx, Ly, offset} = f.head, nv = f.head.n_vertices;
    const polys = unwrapCells(f);
    let maxExtent = 0, bx0 = 0, bx1 = Lx, by0 = 0, by1 = Ly;
    for (const p of polys) {
      let x0 = Infinity, x1 = -Infinity, y0 = Infinity, y1 = -Infinity;
      for (let k = 0; k < p.length; k += 2) {
        x0 = Math.min(x0, p[k]); x1 = Math.max(x1, p[k]);
        y0 = Math.min(y0, p[k + 1]); y1 = Math.max(y1, p[k + 1]);
      }
      maxExtent = Math.max(maxExtent, (x1 - x0) / Lx, (y1 - y0) / Ly);
      bx0 = Math.min(bx0, x0); bx1 = Math.max(bx1, x1); by0 = Math.min(by0, y0); by1 = Math.max(by1, y1);
    }
    const need = this.tile ? 0 : Math.max(-bx0, bx1 - Lx, -by0, by1 - Ly);
    this.pad = Math.max(this.pad, need, 0.06 * Math.max(Lx, Ly));
    const pad = this.pad, top = 18;
    const s = Math.min((W - 8) / (Lx + 2 * pad), (H - 8 - top) / (Ly + 2 * pad));
    const ox = (W - s * Lx) / 2, oy = top + (H - top - s * Ly) / 2;
    const X = x => ox + s * x, Y = y => oy + s * (Ly - y);

    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.fillStyle = "#fff";
    ctx.fillRect(0, 0, W, H);

    // cell colours
    const nc = polys.length, fills = new Array(nc);
    let lo = Infinity, hi = -Infinity;
    if (this.colourBy === "shape") {
      const q = new Float64Array(nc);
      for (let c = 0; c < nc; c++) {
        q[c] = f.perimeter[c] / Math.sqrt(f.area[c]);
        lo = Math.min(lo, q[c]); hi = Math.max(hi, q[c]);
      }
      for (let c = 0; c < nc; c++) fills[c] = viridis(hi > lo ? (q[c] - lo) / (hi - lo) : 0.5);
    } else {
      for (let c = 0; c < nc; c++) fills[c] = TYPE_COLOURS[f.type[c] & 1];
    }
    const images = [];
    for (const ky of this.tile ? [-1, 0, 1] : [0])
      for (const kx of this.tile ? [-1, 0, 1] : [0]) images.push([kx * Lx + ky * offset, ky * Ly]);

    ctx.save();
    if (this.tile) { ctx.beginPath(); ctx.rect(X(0), Y(Ly), s * Lx, s * Ly); ctx.clip(); }
    for (let c = 0; c < nc; c++) {
      const p = polys[c];
      ctx.fillStyle = fills[c];
      for (const [dx, dy] of images) {
        ctx.beginPath();
        for (let k = 0; k < p.length; k += 2) ctx.lineTo(X(p[k] + dx), Y(p[k + 1] + dy));
        ctx.closePath();
        ctx.fill();
      }
    }

    // edges: width proportional to tension (compressed edges keep a thin line), drawn in
    // a few width classes so that a frame is a handful of strokes
    const BINS = 8, maxW = Math.max(2, 0.14 * s), minW = 0.6;
    const paths = Array.from({length: BINS}, () => new Path2D());
    const tens = this.showTension ? edgeTensions(f) : null;
    let tmax = 0;
    if (tens) for (const v of tens.values()) tmax = Math.max(tmax, v);
    for (let c = 0; c < nc; c++) {
      const p = polys[c], a = f.offsets[c], n = p.length / 2;
      for (let k = 0; k < n; k++) {
        let bin = 0;
        if (tens && tmax > 0) {
          const u = f.indices[a + k], v = f.indices[a + (k + 1) % n];
          const t = tens.get(Math.min(u, v) * nv + Math.max(u, v));
          bin = Math.min(BINS - 1, Math.max(0, Math.round((BINS - 1) * t / tmax)));
        }
        const k2 = (k + 1) % n;
        for (const [dx, dy] of images) {
          paths[bin].moveTo(X(p[2 * k] + dx), Y(p[2 * k + 1] + dy));
          paths[bin].lineTo(X(p[2 * k2] + dx), Y(p[2 * k2 + 1] + dy));
        }
      }
    }
    ctx.strokeStyle = "#202020";
    ctx.lineCap = "round";
    for (let b = 0; b < BINS; b++) {
      ctx.lineWidth = tens && tmax > 0 ? Math.max(minW, maxW * b / (BINS - 1)) : 1;
      ctx.stroke(paths[b]);
    }
    ctx.restore();

    // the box, and the Lees-Edwards offset: the image above is shifted by +offset in x
    ctx.setLineDash([5, 4]);
    ctx.strokeStyle = "#555";
    ctx.lineWidth = 1;
    ctx.strokeRect(X(0), Y(Ly), s * Lx, s * Ly);
    ctx.setLineDash([]);
    const off = ((offset % Lx) + Lx) % Lx, ay = Y(Ly) - 0.5 * Math.min(s * pad, 18) - 2;
    ctx.strokeStyle = ctx.fillStyle = "#b71c1c";
    ctx.lineWidth = 2;
    ctx.beginPath(); ctx.moveTo(X(0), ay); ctx.lineTo(X(off), ay); ctx.stroke();
    ctx.beginPath(); ctx.moveTo(X(off), ay - 5); ctx.lineTo(X(off), Y(Ly)); ctx.stroke();
    ctx.beginPath(); ctx.moveTo(X(off), ay); ctx.lineTo(X(off) - 6, ay - 4); ctx.lineTo(X(off) - 6, ay + 4);
    ctx.fill();
    ctx.font = "12px sans-serif";
    ctx.textAlign = "left";
    ctx.fillText("Lees-Edwards offset " + offset.toFixed(3) + "  (box " + Lx.toFixed(2) + " x " +
                 Ly.toFixed(2) + ")", 6, 13);
    if (this.colourBy === "shape" && hi >= lo) {
      for (let i = 0; i < 60; i++) { ctx.fillStyle = viridis(i / 59); ctx.fillRect(W - 150 + 2 * i, 4, 2, 10); }
      ctx.fillStyle = "#333";
      ctx.textAlign = "right";
      ctx.fillText(lo.toFixed(2), W - 153, 13);
      ctx.textAlign = "left";
      ctx.fillText(hi.toFixed(2), W - 28, 13);
    }
    this.stats.frames++;
    Object.assign(this.stats, {cellsDrawn: nc, maxExtent, step: f.head.step, nCells: f.head.n_cells,
                               seq: f.head.seq, maxTension: tmax});
  }
}
