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
    const stride = s => Math.max(1, Math.floor(s.x.length / (3 * pw)));
    for (const s of series) {
      if (!s.band) continue;
      const k = stride(s), top = [], bot = [];
      for (let i = 0; i < s.x.length; i += k) {
        const y = s.y[i], e = s.band[i];
        if (!ok(y) || !Number.isFinite(e)) continue;
        top.push([X(s.x[i]), Y(fy(y + e))]);
        bot.push([X(s.x[i]), Y(fy(ok(y - e) ? y - e : y))]);
      }
      if (top.length < 2) continue;
      ctx.globalAlpha = 0.25;
      ctx.fillStyle = s.colour;
      ctx.beginPath();
      top.forEach(([px, py], i) => i ? ctx.lineTo(px, py) : ctx.moveTo(px, py));
      for (let i = bot.length - 1; i >= 0; i--) ctx.lineTo(bot[i][0], bot[i][1]);
      ctx.closePath();
      ctx.fill();
      ctx.globalAlpha = 1;
    }
    for (const s of series) {
      const k = stride(s);
      ctx.strokeStyle = s.colour;
      ctx.lineWidth = s.width || 1.2;
      ctx.beginPath();
      let pen = false;
      for (let i = 0; i < s.x.length; i += k) {
        const y = s.y[i];
        if (!ok(y)) { pen = false; continue; }
        const px = X(s.x[i]), py = Y(fy(y));
        if (pen) ctx.lineTo(px, py); else ctx.moveTo(px, py);
        pen = true;
      }
      ctx.stroke();
    }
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
