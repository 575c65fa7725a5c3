// plot.js: a small line plot on a canvas. Linear x; linear or log y; each series may carry
// an error band (half-widths). Values that are null, NaN or (on a log scale) <= 0 break the line.
//
// Drawn incrementally, because a software-rendered page pays for every pixel it rasterizes
// (a full redraw of three long traces cost 15-18 ms of CPU): each series is kept decimated to
// pixel columns (first, min, max, last of each column's samples: a one-sample spike stays
// visible), new samples only update the last columns, and a redraw with the same scales
// repaints only the strip of columns that changed, over a cached picture of the axes, grid and
// labels. The scales change rarely: the x axis grows by a quarter of the data's span when the
// data reach its end, the y axis is rounded out to its tick step. A draw with no new sample and
// no new scale repaints nothing.
"use strict";

function niceStep(span, n) {
  const raw = span / n, mag = Math.pow(10, Math.floor(Math.log10(raw)));
  return [1, 2, 5, 10].map(m => m * mag).find(s => s >= raw);
}

function niceTicks(lo, hi, n) {
  const span = hi - lo;
  if (!(span > 0)) return [lo];
  const step = niceStep(span, n), out = [];
  for (let t = Math.ceil(lo / step) * step; t <= hi + step * 1e-9; t += step) out.push(Math.abs(t) < step * 1e-9 ? 0 : t);
  return out;
}

function fmt(v) {
  if (v === 0) return "0";
  const a = Math.abs(v);
  return (a >= 1e4 || a < 1e-3) ? v.toExponential(1) : String(+v.toPrecision(3));
}

// One series' samples as runs, one per pixel column (or more where a break falls inside it):
// px, and the first, min, max and last of its values (y on the plot's scale, log10 for a log
// plot); pen: joined to the run before. With a band, also hi and lo of the band.
class Columns {
  constructor(s, logY) {
    this.x = s.x; this.y = s.y; this.band = s.band || null; this.logY = logY;
    this.n = 0;              // samples consumed
    this.points = 0;         // of which drawable
    this.x0 = Infinity; this.x1 = -Infinity; this.y0 = Infinity; this.y1 = -Infinity;
    this.runs = [];          // {px, first, min, max, last, pen, hi, lo}
    this.broken = true;      // the next drawable sample starts a new line
    this.dirty = Infinity;   // the leftmost column changed since the last draw
  }
  matches(s, logY) {
    return this.x === s.x && this.y === s.y && this.band === (s.band || null) && this.logY === logY &&
      s.x.length >= this.n;
  }
  ok(y) { return y !== null && Number.isFinite(y) && (!this.logY || y > 0); }
  fy(y) { return this.logY ? Math.log10(y) : y; }
  // the bounds of the samples not consumed yet (the scales are chosen from all bounds)
  scan() {
    for (let i = this.n; i < this.x.length; i++) {
      const x = this.x[i], y = this.y[i];
      if (!this.ok(y) || !Number.isFinite(x)) continue;
      if (x < this.x0) this.x0 = x;
      if (x > this.x1) this.x1 = x;
      let hi = y, lo = y;
      if (this.band) {
        const e = this.band[i];
        if (Number.isFinite(e)) { hi = y + e; if (this.ok(y - e)) lo = y - e; }
      }
      const a = this.fy(lo), b = this.fy(hi);
      if (a < this.y0) this.y0 = a;
      if (b > this.y1) this.y1 = b;
    }
  }
  // consume the new samples into runs, with X mapping x to a pixel column
  consume(X) {
    const runs = this.runs;
    for (let i = this.n; i < this.x.length; i++) {
      const x = this.x[i], y = this.y[i];
      if (!this.ok(y) || !Number.isFinite(x)) { if (!this.band) this.broken = true; continue; }
      this.points++;
      const px = Math.round(X(x)), v = this.fy(y);
      let hi = -Infinity, lo = Infinity;  // (a sample without a half-width adds nothing to the band)
      if (this.band) {
        const e = this.band[i];
        if (Number.isFinite(e)) { hi = this.fy(y + e); lo = this.ok(y - e) ? this.fy(y - e) : v; }
      }
      const r = runs.length ? runs[runs.length - 1] : null;
      if (r && r.px === px && !this.broken) {
        r.last = v;
        if (v < r.min) r.min = v;
        if (v > r.max) r.max = v;
        if (hi > r.hi) r.hi = hi;
        if (lo < r.lo) r.lo = lo;
      } else {
        const pen = !this.broken && r !== null;
        runs.push({px, first: v, min: v, max: v, last: v, pen, hi, lo});
        // a new run changes the pixels from the run it joins on (sparse samples lie far apart)
        const from = r !== null ? r.px : px;
        if (from < this.dirty) this.dirty = from;
      }
      this.broken = false;
      if (px < this.dirty) this.dirty = px;
    }
    this.n = this.x.length;
  }
  reset() {
    this.n = 0; this.points = 0; this.runs = []; this.broken = true; this.dirty = Infinity;
  }
}

class Plot {
  constructor(canvas, xlabel, ylabel) {
    this.canvas = canvas;
    this.ctx = canvas.getContext("2d", {alpha: false});  // opaque (as tissue.js); every first draw is full
    this.xlabel = xlabel;
    this.ylabel = ylabel;
    this.logY = false;
    this.margin = {l: 62, r: 10, t: 8, b: 34};
    this.cols = new Map();   // series name -> Columns
    this.view = null;        // {x0, x1, y0, y1, logY, legend}: the scales last drawn
    this.layer = null;       // the axes, grid and labels of this.view, offscreen
    // what the draws did, for the tests: full redraws, strips, draws that found nothing new
    this.stats = {full: 0, strips: 0, idle: 0, stripPx: 0};
    this.stale = false;      // invalidate(): the next draw repaints everything
  }

  // the next draw repaints the whole plot (on the scales it has, unless the data need others)
  invalidate() { this.stale = true; }

  // series: [{name, colour, x, y, band (optional array of half-widths), width}]. The x, y and
  // band arrays may grow between draws (only their new entries are read); a new array, a
  // shorter one or another log setting is read again from the start.
  draw(series) {
    const m = this.margin, W = this.canvas.width, H = this.canvas.height;
    const pw = W - m.l - m.r, ph = H - m.t - m.b;
    const cs = series.map(s => {
      let c = this.cols.get(s.name);
      if (!c || !c.matches(s, this.logY)) { c = new Columns(s, this.logY); this.cols.set(s.name, c); }
      c.scan();
      return c;
    });
    for (const name of Array.from(this.cols.keys())) if (!series.some(s => s.name === name)) this.cols.delete(name);
    let x0 = Infinity, x1 = -Infinity, y0 = Infinity, y1 = -Infinity;
    for (const c of cs) {
      x0 = Math.min(x0, c.x0); x1 = Math.max(x1, c.x1); y0 = Math.min(y0, c.y0); y1 = Math.max(y1, c.y1);
    }
    const any = x0 <= x1;
    const legend = series.map(s => s.name + "\u0000" + s.colour).join("\u0001");
    const v = this.view;
    let view = v;
    if (!v || v.logY !== this.logY || v.legend !== legend || v.any !== any ||
        (any && (x0 < v.x0 || x1 > v.x1 || y0 < v.y0 || y1 > v.y1))) {
      view = this.scales(any, x0, x1, y0, y1, legend);
    }
    const X = x => m.l + (x - view.x0) / (view.x1 - view.x0) * pw;
    const newX = !v || view.x0 !== v.x0 || view.x1 !== v.x1;
    if (newX) for (const c of cs) c.reset();  // the pixel columns moved: decimate again
    for (const c of cs) c.consume(X);
    this.points = cs.reduce((a, c) => a + c.points, 0);
    this.xmax = any ? x1 : undefined;
    this.drawnPoints = cs.reduce((a, c) => a + 4 * c.runs.length, 0);  // at most 4 per column and series
    const full = view !== v || this.stale;
    const dirty = Math.min(...cs.map(c => c.dirty));
    for (const c of cs) c.dirty = Infinity;
    if (!full && dirty === Infinity) { this.stats.idle++; return; }
    this.view = view;
    this.stale = false;
    const ctx = this.ctx;
    if (full) {
      if (view !== v || !this.layer) this.layer = this.axes(view, series);
      ctx.drawImage(this.layer, 0, 0);
      this.stats.full++;
      if (any) this.curves(series, cs, view, -Infinity, m.l, m.l + pw);
      this.legend(series, -Infinity);
      return;
    }
    // a strip: from a little left of the first changed column (a line's width) to the end
    const left = Math.max(m.l, dirty - 3), right = m.l + pw;
    ctx.drawImage(this.layer, left, 0, W - left, H, left, 0, W - left, H);
    this.stats.strips++;
    this.stats.stripPx = right - left;
    this.curves(series, cs, view, left - 2, left, right);
    this.legend(series, left);
  }

  // scales for these bounds, with room to grow: x by a quarter of its span past the data's
  // end (or start, for data that run leftwards), y out to its tick step
  scales(any, x0, x1, y0, y1, legend) {
    const v = this.view, logY = this.logY;
    if (!any) return {any, logY, legend, x0: 0, x1: 1, y0: 0, y1: 1};
    let X0, X1;
    const span = x1 - x0;
    if (!(span > 0)) { X0 = x0 - 0.5; X1 = x1 + 0.5; }
    else if (v && v.any && x0 >= v.x0 && x1 <= v.x1) { X0 = v.x0; X1 = v.x1; }
    else if (v && v.any && x0 < v.x0 && x1 <= v.x1) { X0 = x1 - 1.25 * span; X1 = x1; }
    else { X0 = x0; X1 = x0 + 1.25 * span; }
    let Y0, Y1;
    if (v && v.any && v.logY === logY && y0 >= v.y0 && y1 <= v.y1) { Y0 = v.y0; Y1 = v.y1; }
    else if (logY) {
      Y0 = Math.floor(y0); Y1 = Math.ceil(y1);
      if (Y1 - Y0 < 1) { Y0 -= 0.5; Y1 += 0.5; }
      else { const pad = 0.05 * (Y1 - Y0); if (y0 - Y0 < pad) Y0 -= pad; if (Y1 - y1 < pad) Y1 += pad; }
    } else {
      let lo = y0, hi = y1;
      if (hi === lo) { const d = Math.abs(lo) * 0.1 || 0.5; lo -= d; hi += d; }
      const pad = 0.05 * (hi - lo), step = niceStep(hi - lo + 2 * pad, 5);
      Y0 = Math.floor((lo - pad) / step) * step; Y1 = Math.ceil((hi + pad) / step) * step;
    }
    return {any, logY, legend, x0: X0, x1: X1, y0: Y0, y1: Y1};
  }

  // the picture of the axes for this view: background, frame, grid, ticks, labels
  axes(view, series) {
    const m = this.margin, W = this.canvas.width, H = this.canvas.height, pw = W - m.l - m.r, ph = H - m.t - m.b;
    const layer = this.layer && this.layer.width === W && this.layer.height === H ? this.layer : document.createElement("canvas");
    layer.width = W; layer.height = H;  // (clears it)
    const ctx = layer.getContext("2d", {alpha: false});
    ctx.fillStyle = "#fff";
    ctx.fillRect(0, 0, W, H);
    ctx.strokeStyle = "#999";
    ctx.strokeRect(m.l, m.t, pw, ph);
    ctx.fillStyle = "#444";
    ctx.font = "11px sans-serif";
    ctx.textAlign = "center";
    ctx.fillText(this.xlabel, m.l + pw / 2, H - 4);
    ctx.save();
    ctx.translate(12, m.t + ph / 2);
    ctx.rotate(-Math.PI / 2);
    ctx.fillText(this.ylabel + (this.logY ? " (log)" : ""), 0, 0);
    ctx.restore();
    if (!view.any) {
      ctx.fillText("no data yet", m.l + pw / 2, m.t + ph / 2);
      return layer;
    }
    const X = x => m.l + (x - view.x0) / (view.x1 - view.x0) * pw;
    const Y = v => m.t + ph - (v - view.y0) / (view.y1 - view.y0) * ph;
    ctx.strokeStyle = "#eee";
    ctx.beginPath();
    const xt = niceTicks(view.x0, view.x1, 6);
    const yt = this.logY ? niceTicks(Math.floor(view.y0), Math.ceil(view.y1), Math.min(6, Math.ceil(view.y1) - Math.floor(view.y0)))
      .filter(t => t >= view.y0 && t <= view.y1 && Number.isInteger(t)) : niceTicks(view.y0, view.y1, 5);
    for (const t of xt) { ctx.moveTo(X(t), m.t); ctx.lineTo(X(t), m.t + ph); }
    for (const t of yt) { ctx.moveTo(m.l, Y(t)); ctx.lineTo(m.l + pw, Y(t)); }
    ctx.stroke();
    for (const t of xt) ctx.fillText(fmt(t), X(t), m.t + ph + 13);
    ctx.textAlign = "right";
    for (const t of yt) ctx.fillText(this.logY ? "1e" + t : fmt(t), m.l - 4, Y(t) + 4);
    if (!this.logY && view.y0 < 0 && view.y1 > 0) {
      ctx.strokeStyle = "#bbb";
      ctx.beginPath(); ctx.moveTo(m.l, Y(0)); ctx.lineTo(m.l + pw, Y(0)); ctx.stroke();
    }
    return layer;
  }

  // the bands, then the lines, of the runs from column `from` on, clipped to [left, right)
  curves(series, cs, view, from, left, right) {
    const ctx = this.ctx, m = this.margin, H = this.canvas.height, ph = H - m.t - m.b;
    const Y = v => m.t + ph - (v - view.y0) / (view.y1 - view.y0) * ph;
    ctx.save();
    ctx.beginPath(); ctx.rect(left, m.t, right - left, ph); ctx.clip();
    const start = runs => {  // the first run to draw: one before `from`, to join it
      let k = runs.length;
      while (k > 0 && runs[k - 1].px >= from) k--;
      return Math.max(0, k - 1);
    };
    series.forEach((s, i) => {
      if (!s.band) return;
      const all = cs[i].runs, runs = [];
      for (let k = start(all); k < all.length; k++) if (all[k].hi >= all[k].lo) runs.push(all[k]);
      if (runs.length < 2) return;
      ctx.globalAlpha = 0.25;
      ctx.fillStyle = s.colour;
      ctx.beginPath();
      ctx.moveTo(runs[0].px, Y(runs[0].hi));
      for (let k = 1; k < runs.length; k++) ctx.lineTo(runs[k].px, Y(runs[k].hi));
      for (let k = runs.length - 1; k >= 0; k--) ctx.lineTo(runs[k].px, Y(runs[k].lo));
      ctx.closePath();
      ctx.fill();
      ctx.globalAlpha = 1;
    });
    series.forEach((s, i) => {
      const runs = cs[i].runs;
      ctx.strokeStyle = s.colour;
      ctx.lineWidth = s.width || 1.2;
      ctx.beginPath();
      for (let k = start(runs); k < runs.length; k++) {
        const r = runs[k], px = r.px, first = Y(r.first);
        if (r.pen && k > 0) ctx.lineTo(px, first); else ctx.moveTo(px, first);
        if (r.min !== r.max) { ctx.lineTo(px, Y(r.max)); ctx.lineTo(px, Y(r.min)); }
        ctx.lineTo(px, Y(r.last));
      }
      ctx.stroke();
    });
    ctx.restore();
    ctx.lineWidth = 1;
  }

  // the legend, over the curves (clipped to x >= left when only a strip was redrawn)
  legend(series, left) {
    const ctx = this.ctx, m = this.margin;
    ctx.font = "11px sans-serif";
    let lx = m.l + 8;
    const spans = series.map(s => { const w = 26 + ctx.measureText(s.name).width, a = lx; lx += w; return a; });
    if (lx <= left) return;
    ctx.save();
    if (left > -Infinity) { ctx.beginPath(); ctx.rect(left, 0, this.canvas.width - left, m.t + 16); ctx.clip(); }
    ctx.textAlign = "left";
    series.forEach((s, i) => {
      ctx.fillStyle = s.colour;
      ctx.fillRect(spans[i], m.t + 7, 14, 3);
      ctx.fillStyle = "#333";
      ctx.fillText(s.name, spans[i] + 18, m.t + 12);
    });
    ctx.restore();
  }
}
