// plot.js: a small line plot on a canvas. Linear x; linear or log y; each series may carry
// an error band (half-widths). Values that are null, NaN or (on a log scale) <= 0 break the line.
"use strict";

function niceTicks(lo, hi, n) {
  const span = hi - lo;
  if (!(span > 0)) return [lo];
  const raw = span / n, mag = Math.pow(10, Math.floor(Math.log10(raw)));
  const step = [1, 2, 5, 10].map(m => m * mag).find(s => s >= raw);
  const out = [];
  for (let t = Math.ceil(lo / step) * step; t <= hi + step * 1e-9; t += step) out.push(Math.abs(t) < step * 1e-9 ? 0 : t);
  return out;
}

function fmt(v) {
  if (v === 0) return "0";
  const a = Math.abs(v);
  return (a >= 1e4 || a < 1e-3) ? v.toExponential(1) : String(+v.toPrecision(3));
}

// Decimation to the canvas width: walk the points in order and cut them into runs that fall
// in one pixel column; each run is drawn as (first, min, max, last) of its screen y, which
// looks exactly like drawing every point (the "M4" rule), so a draw costs O(points) of
// arithmetic but only O(width) of path, whatever the number of samples. With band, each run
// also gives the top and bottom of the error band (max of y + e, min of y - e).
// emit(px, run, pen): pen is false after a break (a value that cannot be drawn).
function runs(s, X, Y, fy, ok, emit, band) {
  let col = null, r = null, pen = false;
  const flush = () => { if (r) { emit(col, r, pen); pen = true; r = null; } };
  for (let i = 0; i < s.x.length; i++) {
    const y = s.y[i];
    if (!ok(y) || !Number.isFinite(s.x[i])) { if (!band) { flush(); pen = false; } continue; }
    let e = 0;
    if (band) { e = s.band[i]; if (!Number.isFinite(e)) continue; }
    const px = Math.round(X(s.x[i])), py = Y(fy(y));
    if (px !== col) { flush(); col = px; }
    if (band) {
      const hi = Y(fy(y + e)), lo = Y(fy(ok(y - e) ? y - e : y));
      if (!r) r = {hi, lo}; else { r.hi = Math.min(r.hi, hi); r.lo = Math.max(r.lo, lo); }
    } else if (!r) {
      r = {first: py, last: py, min: py, max: py};
    } else {
      r.last = py; if (py < r.min) r.min = py; if (py > r.max) r.max = py;
    }
  }
  flush();
}

class Plot {
  constructor(canvas, xlabel, ylabel) {
    this.canvas = canvas;
    this.ctx = canvas.getContext("2d");
    this.xlabel = xlabel;
    this.ylabel = ylabel;
    this.logY = false;
    this.margin = {l: 62, r: 10, t: 8, b: 34};
  }

  // series: [{name, colour, x, y, band (optional array of half-widths), width}]
  draw(series) {
    const ctx = this.ctx, W = this.canvas.width, H = this.canvas.height, m = this.margin;
    const pw = W - m.l - m.r, ph = H - m.t - m.b;
    ctx.clearRect(0, 0, W, H);
    ctx.fillStyle = "#fff";
    ctx.fillRect(0, 0, W, H);
    const ok = y => y !== null && Number.isFinite(y) && (!this.logY || y > 0);
    const fy = y => this.logY ? Math.log10(y) : y;
    let x0 = Infinity, x1 = -Infinity, y0 = Infinity, y1 = -Infinity, n = 0;
    for (const s of series) {
      for (let i = 0; i < s.x.length; i++) {
        const y = s.y[i];
        if (!ok(y) || !Number.isFinite(s.x[i])) continue;
        n++;
        x0 = Math.min(x0, s.x[i]); x1 = Math.max(x1, s.x[i]);
        const e = s.band ? (s.band[i] || 0) : 0;
        const lo = ok(y - e) ? y - e : y;
        y0 = Math.min(y0, fy(lo)); y1 = Math.max(y1, fy(y + e));
      }
    }
    this.points = n;
    this.xmax = n ? x1 : undefined;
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
    if (n === 0) {
      ctx.fillText("no data yet", m.l + pw / 2, m.t + ph / 2);
      return;
    }
    if (x1 === x0) { x0 -= 0.5; x1 += 0.5; }
    if (y1 === y0) { const d = Math.abs(y0) * 0.1 || 0.5; y0 -= d; y1 += d; }
    const pad = 0.05 * (y1 - y0);
    y0 -= pad; y1 += pad;
    const X = x => m.l + (x - x0) / (x1 - x0) * pw;
    const Y = v => m.t + ph - (v - y0) / (y1 - y0) * ph;

    // ticks and grid
    ctx.strokeStyle = "#eee";
    ctx.textAlign = "center";
    for (const t of niceTicks(x0, x1, 6)) {
      ctx.beginPath(); ctx.moveTo(X(t), m.t); ctx.lineTo(X(t), m.t + ph); ctx.stroke();
      ctx.fillText(fmt(t), X(t), m.t + ph + 13);
    }
    ctx.textAlign = "right";
    const yt = this.logY ? niceTicks(Math.floor(y0), Math.ceil(y1), Math.min(6, Math.ceil(y1) - Math.floor(y0)))
      .filter(t => t >= y0 && t <= y1 && Number.isInteger(t)) : niceTicks(y0, y1, 5);
    for (const t of yt) {
      ctx.beginPath(); ctx.moveTo(m.l, Y(t)); ctx.lineTo(m.l + pw, Y(t)); ctx.stroke();
      ctx.fillText(this.logY ? "1e" + t : fmt(t), m.l - 4, Y(t) + 4);
    }
    if (!this.logY && y0 < 0 && y1 > 0) {
      ctx.strokeStyle = "#bbb";
      ctx.beginPath(); ctx.moveTo(m.l, Y(0)); ctx.lineTo(m.l + pw, Y(0)); ctx.stroke();
    }

    ctx.save();
    ctx.beginPath(); ctx.rect(m.l, m.t, pw, ph); ctx.clip();
    let drawn = 0;
    for (const s of series) {
      if (!s.band) continue;
      const top = [], bot = [];
      runs(s, X, Y, fy, ok, (px, r) => {
        top.push(px, r.hi);
        bot.push(px, r.lo);
      }, true);
      if (top.length < 4) continue;
      ctx.globalAlpha = 0.25;
      ctx.fillStyle = s.colour;
      ctx.beginPath();
      ctx.moveTo(top[0], top[1]);
      for (let i = 2; i < top.length; i += 2) ctx.lineTo(top[i], top[i + 1]);
      for (let i = bot.length - 2; i >= 0; i -= 2) ctx.lineTo(bot[i], bot[i + 1]);
      ctx.closePath();
      ctx.fill();
      ctx.globalAlpha = 1;
    }
    for (const s of series) {
      ctx.strokeStyle = s.colour;
      ctx.lineWidth = s.width || 1.2;
      ctx.beginPath();
      runs(s, X, Y, fy, ok, (px, r, pen) => {
        if (pen) ctx.lineTo(px, r.first); else ctx.moveTo(px, r.first);
        if (r.min !== r.max) { ctx.lineTo(px, r.min); ctx.lineTo(px, r.max); }
        if (r.last !== r.max || r.min !== r.max) ctx.lineTo(px, r.last);
        drawn += 4;
      }, false);
      ctx.stroke();
    }
    this.drawnPoints = drawn;  // path points drawn: at most 4 per pixel column and series
    ctx.restore();
    ctx.lineWidth = 1;

    // legend
    ctx.textAlign = "left";
    let lx = m.l + 8;
    for (const s of series) {
      ctx.fillStyle = s.colour;
      ctx.fillRect(lx, m.t + 7, 14, 3);
      ctx.fillStyle = "#333";
      ctx.fillText(s.name, lx + 18, m.t + 12);
      lx += 26 + ctx.measureText(s.name).width;
    }
  }
}
