"""The browser dashboard (clients/dashboard) in a real headless Chromium against a real
`tissued serve` on free 127.0.0.1 ports.

Every wait is on a condition (WebDriverWait, bounded); nothing depends on how fast the
machine is. Screenshots go to $DASHBOARD_ARTIFACTS (the meson build dir) as test artifacts.
The tests run in file order: the last ones restart the gateway and the server.
"""
import json
import math
import os
import shutil
import sys
import tempfile
import time

import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, os.path.join(ROOT, "clients", "python"))
sys.path.insert(0, os.path.join(ROOT, "clients", "dashboard"))

from tissued_client import Client, InvalidParams, TissuedError  # noqa: E402
from tissued_client.local import LocalServer  # noqa: E402

from headless import Gateway, chromium, stats  # noqa: E402
from selenium.webdriver.common.by import By  # noqa: E402
from selenium.webdriver.common.keys import Keys  # noqa: E402
from selenium.common.exceptions import TimeoutException  # noqa: E402
from selenium.webdriver.support.ui import Select, WebDriverWait  # noqa: E402

ARTIFACTS = os.environ.get("DASHBOARD_ARTIFACTS") or tempfile.gettempdir()
WAIT = 40  # seconds: the bound on every wait, never a measured threshold

SCENE = {"name": "dashboard-test",
         "tissue": {"cells": 36, "seed": 4, "prepare": {"time": 0, "relax_time": 0}},
         "dynamics": {"shear_rate": 1e-3, "v": 0.12},
         "protocol": [{"for": {"steps": 10 ** 10}}],
         "observe": {"every": 50, "snapshot_every": 200}}

TYPE_COLOURS = ((0x9e, 0xca, 0xe1), (0xfd, 0xae, 0x6b))  # tissue.js / tissued_client.draw


def until(d, cond, what):
    """Wait (bounded) until cond(stats) holds; the message names what did not happen, and
    what the page last said (its stats), so that a failure says where it stopped."""
    last = {}

    def check(drv):
        s = last["stats"] = stats(drv)
        return s if cond(s) else None
    try:
        return WebDriverWait(d, WAIT, poll_frequency=0.05).until(check, message=what)
    except TimeoutException:
        raise TimeoutException("%s; the page's last stats: %s" % (what, json.dumps(last.get("stats"))))


def server_until(cond, what):
    t_end = time.monotonic() + WAIT
    while time.monotonic() < t_end:
        v = cond()
        if v:
            return v
        time.sleep(0.05)
    raise AssertionError("the server never got there: " + what)


def shot(d, name):
    d.save_screenshot(os.path.join(ARTIFACTS, "dashboard-%s.png" % name))


def type_into(d, element_id, text):
    el = d.find_element(By.ID, element_id)
    el.click()
    el.send_keys(Keys.CONTROL, "a")
    el.send_keys(text, Keys.ENTER)


def message(d):
    return d.find_element(By.ID, "msg-what").text, d.find_element(By.ID, "msg-text").text


@pytest.fixture(scope="module")
def env():
    tmp = tempfile.mkdtemp(prefix="dashboard-test-")
    srv = LocalServer(scene=SCENE)
    srv.start()
    # --cpu-headroom 0: frame rates follow the pages only, not this shared machine's load
    # (the load rule is test_gateway_units' business)
    gw = Gateway(srv.control, extra_args=["--status-hz", "5", "--nice", "0", "--cpu-headroom", "0"])
    browsers = []
    e = {"srv": srv, "gw": gw, "tmp": tmp, "browsers": browsers}
    def second():
        # started by the test that needs it, not beside the others' waits (a Chromium
        # starting takes seconds of CPU: on a loaded machine the first page's frames
        # ran out of their bound while one started in the background)
        if "second_d" not in e:
            e["second_d"] = chromium(tmp)
            browsers.append(e["second_d"])
        return e["second_d"]

    try:
        gw.start()
        browsers.append(chromium(tmp))
        browsers[0].get(gw.url)
        e["d"] = browsers[0]
        e["c"] = Client(srv.control, timeout=10)
        e["second"] = second
        yield e
    finally:
        if "c" in e:
            e["c"].close()
        for b in browsers:
            b.quit()
        e["gw"].stop()
        e["srv"].stop()
        shutil.rmtree(tmp, ignore_errors=True)


def test_tissue_drawn_from_snapshots(env):
    d, c = env["d"], env["c"]
    n_cells = c.status()["fixed"]["n_cells"]
    st = until(d, lambda s: s["framesDrawn"] >= 3, "three snapshot frames drawn")
    assert st["cellsDrawn"] == st["frameCells"] == n_cells == 36
    # this server's frame topic and batch streams (test_gateway_old_server: without): the
    # page has stress rows, and the server published not one plain stress message
    assert (st["framesMode"], st["stressMode"]) == ("frame", "batch")
    until(d, lambda s: s["samples"] > 0, "stress rows on the page")
    assert c.status()["sequences"]["stress"] == 0
    # a frame of the running server (the frame topic: at the step it was asked for, off the
    # snapshot cadence), not ahead of it, and newer than the first
    first = st["frameStep"]
    assert 0 < first <= c.status()["step"]
    st = until(d, lambda s: s["frameStep"] > first, "a newer frame")
    assert st["frameStep"] <= c.status()["step"]
    # unwrapped across the periodic box: no cell spans half the box (a torn one would)
    assert 0 < st["maxExtent"] < 0.5
    px = d.execute_script("""
        const c = document.getElementById('tissue'), d = c.getContext('2d')
            .getImageData(0, 0, c.width, c.height).data, cols = arguments[0];
        let ink = 0, hits = cols.map(() => 0);
        for (let i = 0; i < d.length; i += 4) {
          if (d[i] < 245 || d[i + 1] < 245 || d[i + 2] < 245) ink++;
          cols.forEach((k, j) => { if (Math.abs(d[i] - k[0]) + Math.abs(d[i + 1] - k[1]) +
                                        Math.abs(d[i + 2] - k[2]) < 6) hits[j]++; });
        }
        return {n: d.length / 4, ink, hits};""", [list(t) for t in TYPE_COLOURS])
    assert px["ink"] > 0.3 * px["n"]
    for h in px["hits"]:  # both cell types fill a good part of the picture
        assert h > 0.05 * px["n"]
    # each edge stroked once where its two cells draw it at the same place (twice only across
    # the box, where they lie in different images): half the cells' vertex entries, and more
    assert st["frameEntries"] / 2 <= st["edgesDrawn"] < 0.75 * st["frameEntries"], st
    shot(d, "tissue")


def test_tissue_by_shape_index_and_periodic_images(env):
    """Colour by shape index: the cells in viridis colours (not the type colours); periodic
    images: the box filled with cells (the images fill the gaps of the whole cells)."""
    d = env["d"]
    box_ink = """
        const V = dashboard.view, f = V.frame, c = V.canvas, W = c.width, H = c.height,
              {Lx, Ly} = f.head, top = 18, s = Math.min((W - 8) / (Lx + 2 * V.pad), (H - 8 - top) / (Ly + 2 * V.pad)),
              ox = (W - s * Lx) / 2, oy = top + (H - top - s * Ly) / 2,
              d = c.getContext('2d').getImageData(Math.ceil(ox) + 3, Math.ceil(oy) + 3,
                                                   Math.floor(s * Lx) - 6, Math.floor(s * Ly) - 6).data,
              types = arguments[0];
        let white = 0, typed = 0, n = d.length / 4;
        for (let i = 0; i < d.length; i += 4) {
          if (d[i] > 245 && d[i + 1] > 245 && d[i + 2] > 245) white++;
          if (types.some(k => Math.abs(d[i] - k[0]) + Math.abs(d[i + 1] - k[1]) + Math.abs(d[i + 2] - k[2]) < 6)) typed++;
        }
        return {white: white / n, typed: typed / n};"""
    types = [list(t) for t in TYPE_COLOURS]
    # (the canvases are opaque, which start black: a view is white before its first frame)
    assert d.execute_script("""const c = document.createElement('canvas'); c.width = c.height = 20;
        new TissueView(c); return Array.from(c.getContext('2d').getImageData(5, 5, 1, 1).data);""") == [255] * 4
    try:
        Select(d.find_element(By.ID, "colour-by")).select_by_value("shape")
        f0 = stats(d)["framesDrawn"]
        until(d, lambda s: s["framesDrawn"] > f0 + 1, "frames drawn by shape index")
        px = d.execute_script(box_ink, types)
        assert px["typed"] < 0.01, px  # no cell left in a type colour
        d.find_element(By.ID, "tile").click()
        f0 = stats(d)["framesDrawn"]
        until(d, lambda s: s["framesDrawn"] > f0 + 1, "frames drawn with periodic images")
        px = d.execute_script(box_ink, types)
        assert px["white"] < 0.02, px  # the box is all cells (and edges)
        shot(d, "shape-tiled")
    finally:
        Select(d.find_element(By.ID, "colour-by")).select_by_value("type")
        if d.find_element(By.ID, "tile").is_selected():
            d.find_element(By.ID, "tile").click()


def test_stress_plot_grows_with_the_servers_samples(env):
    d, srv = env["d"], env["srv"]
    with Client(srv.control, timeout=10) as c2, c2.subscribe("stress", timeout=10) as sub:
        direct = {m["step"]: m for m in sub.collect(n=1000)}
    assert len(direct) == 1000
    last = max(direct)
    st = until(d, lambda s: s["lastStep"] is not None and s["lastStep"] >= last, "the page has the server's samples")
    cols = d.execute_script("return {step: dashboard.cols.step, sxy: dashboard.cols.sxy, "
                            "strain: dashboard.cols.strain, sxx: dashboard.cols.sxx}")
    page = {s: (x, g, xx) for s, x, g, xx in zip(cols["step"], cols["sxy"], cols["strain"], cols["sxx"])}
    # the gateway keeps one in gatewayStride (a power of two, --stress-rows 200 a second of
    # the thousands this server makes), the page every stride-th of those of a long trace
    every = st["stride"] * st["gatewayStride"]
    assert st["gatewayStride"] & (st["gatewayStride"] - 1) == 0
    common = [s for s in direct if s in page]
    assert every < 250 and len(common) >= 2
    for step in common:  # the same numbers, bit for bit, in the right fields
        m = direct[step]
        assert page[step] == (m["sxy"], m["strain"], m["sxx"])
    x0 = st["plotXmax"] if st["plotXmax"] is not None else float("-inf")
    until(d, lambda s: s["plotXmax"] is not None and s["plotXmax"] > x0, "the stress plot grows")


def test_a_slow_page_gets_fewer_frames_and_the_server_builds_only_those(env):
    """A page that takes 0.4 s to acknowledge a frame gets its rate lowered by the gateway;
    and the gateway asks the server's frame topic for each frame it sends (one snapshot per
    subscribe message), so the server (a snapshot every 200 steps: well over a thousand a
    second here) builds no more snapshots than the page receives, plus the one in flight
    and the one asked for while the counts were read."""
    d, c = env["d"], env["c"]

    def built():
        q = c.status()["sequences"]
        return q["snapshot"] + q["frame"]

    d.execute_script("dashboard.ackDelayMs = 400")
    try:
        # to about 1 / (0.4 s plus the drawing)
        st = until(d, lambda s: s["fpsWhy"] is not None and "the page draws" in s["fpsWhy"] and s["fps"] < 3.0,
                   "the gateway lowers this page's frame rate below 3 a second")
        WebDriverWait(d, WAIT).until(lambda drv: "frames: at most" in drv.find_element(By.ID, "events").text)
        f0, q0, s0 = st["framesReceived"], built(), c.status()["step"]
        st = until(d, lambda s: s["framesReceived"] >= f0 + 6, "six more frames")
        f1, q1, s1 = st["framesReceived"], built(), c.status()["step"]
    finally:
        d.execute_script("dashboard.ackDelayMs = 0")
    cadence = (s1 - s0) // 200
    assert cadence > 3 * (f1 - f0), (cadence, f1 - f0)  # the cadence would have built many more
    # the old way (the snapshot topic, subscribed while a page waited) built several per frame
    assert q1 - q0 <= (f1 - f0) + 2, (q1 - q0, f1 - f0)
    # at full speed too: one snapshot built per frame the page gets
    f0, q0 = stats(d)["framesReceived"], built()
    st = until(d, lambda s: s["framesReceived"] >= f0 + 20, "twenty more frames")
    f1, q1 = st["framesReceived"], built()
    assert q1 - q0 <= (f1 - f0) + 2, (q1 - q0, f1 - f0)


def test_typed_value_and_slider_reach_the_server(env):
    d, c = env["d"], env["c"]
    type_into(d, "in-shear_rate", "0.002")
    server_until(lambda: c.status()["params"]["shear_rate"] == 0.002, "shear_rate = 0.002")
    WebDriverWait(d, WAIT).until(lambda drv: message(drv)[0] == "set shear_rate:")
    assert "shear_rate = 0.002" in message(d)[1]
    until(d, lambda s: s["params"]["shear_rate"] == 0.002, "the page shows the new shear rate")
    slider = d.find_element(By.ID, "slide-v")
    before = c.status()["params"]["v"]
    slider.send_keys(Keys.ARROW_RIGHT)
    want = float(d.find_element(By.ID, "in-v").get_attribute("value"))
    assert want > before
    server_until(lambda: c.status()["params"]["v"] == want, "v from the slider")


def test_invalid_values_show_the_servers_words(env):
    d, c = env["d"], env["c"]
    with pytest.raises(InvalidParams) as neg:
        c.set(v=-1)
    with pytest.raises(TissuedError) as text:
        c.call("set", {"v": "fast"})
    for typed, err in (("-1", neg.value), ("fast", text.value)):
        type_into(d, "in-v", typed)
        WebDriverWait(d, WAIT).until(lambda drv: message(drv) == ("set v refused:", err.message),
                                     message="the page shows %r" % err.message)
    shot(d, "refused")


def test_pause_step_resume(env):
    d, c = env["d"], env["c"]
    d.find_element(By.ID, "pause").click()
    server_until(lambda: c.status()["state"] == "paused", "paused")
    until(d, lambda s: s["state"] == "paused", "the page shows paused")
    s0 = c.status()["step"]
    n = d.find_element(By.ID, "step-n")
    n.clear()
    n.send_keys("50")
    d.find_element(By.ID, "step").click()
    server_until(lambda: (lambda s: s["state"] == "paused" and s["pause_reason"] == "goal")(c.status()),
                 "the step goal")
    assert c.status()["step"] == s0 + 50
    until(d, lambda s: s["step"] == s0 + 50, "the page shows the step")
    # and the tissue as it is now, off the snapshot cadence (the gateway asks for it)
    until(d, lambda s: s["frameStep"] == s0 + 50, "the page draws the paused tissue")
    d.find_element(By.ID, "resume").click()
    server_until(lambda: c.status()["state"] == "running", "running")
    until(d, lambda s: s["state"] == "running", "the page shows running")


def test_second_browser_sees_the_same_state(env):
    d, c = env["d"], env["c"]
    d2 = env["second"]()
    d2.get(env["gw"].url)
    st2 = until(d2, lambda s: s["framesDrawn"] >= 1 and s["samples"] > 0, "the second browser draws")
    assert st2["cellsDrawn"] == 36
    type_into(d, "in-p0", "3.85")
    server_until(lambda: c.status()["params"]["p0"] == 3.85, "p0 = 3.85")
    until(d2, lambda s: s["params"]["p0"] == 3.85, "the second browser sees p0 = 3.85")
    WebDriverWait(d2, WAIT).until(lambda drv: drv.find_element(By.ID, "in-p0").get_attribute("value") == "3.85")
    # the event reached both pages' logs
    for b in (d, d2):
        WebDriverWait(b, WAIT).until(lambda drv: "p0=3.85" in drv.find_element(By.ID, "events").text)
    shot(d2, "second-browser")


def test_protocol_record_checkpoint(env):
    d, c, srv = env["d"], env["c"], env["srv"]
    path = os.path.join(env["tmp"], "two-stages.json")
    with open(path, "w") as f:
        json.dump([{"set": {"shear_rate": 5e-4}, "for": {"steps": 400}},
                   {"set": {"shear_rate": 1e-3}, "for": {"steps": 10 ** 9}}], f)
    d.find_element(By.ID, "protocol-file").send_keys(path)
    d.find_element(By.ID, "protocol-replace").click()  # the scene's own protocol is running
    d.find_element(By.ID, "protocol-load").click()
    server_until(lambda: c.status()["protocol"]["n_stages"] == 2, "the two-stage protocol loaded")
    # load (not replace) while it runs: the server's refusal, word for word
    d.find_element(By.ID, "protocol-replace").click()
    with pytest.raises(TissuedError) as busy:
        c.protocol_load([{"for": {"steps": 1}}])
    d.find_element(By.ID, "protocol-load").click()
    WebDriverWait(d, WAIT).until(lambda drv: message(drv)[1] == busy.value.message)
    bad = os.path.join(env["tmp"], "bad.json")
    with open(bad, "w") as f:
        f.write("{not json")
    d.find_element(By.ID, "protocol-file").send_keys(bad)
    d.find_element(By.ID, "protocol-load").click()
    WebDriverWait(d, WAIT).until(lambda drv: "bad.json is not JSON" in message(drv)[1])

    d.find_element(By.ID, "record-start").click()
    server_until(lambda: c.record_status()["recording"], "recording")
    server_until(lambda: c.record_status()["samples"] > 2, "samples recorded")
    d.find_element(By.ID, "record-stop").click()
    server_until(lambda: not c.record_status()["recording"], "recording stopped")
    assert os.path.getsize(os.path.join(srv.dir, "dashboard.h5")) > 0
    d.find_element(By.ID, "checkpoint").click()
    WebDriverWait(d, WAIT).until(lambda drv: message(drv)[1].startswith("wrote checkpoint.h5"))
    assert os.path.getsize(os.path.join(srv.dir, "checkpoint.h5")) > 0


def test_error_band_only_when_samples_carry_sxy_se(env):
    d = env["d"]
    band = "Math.abs(d[i] - 199) + Math.abs(d[i + 1] - 221) + Math.abs(d[i + 2] - 236) < 8"
    count = """const c = document.getElementById('stress'), d = c.getContext('2d')
                   .getImageData(0, 0, c.width, c.height).data;
               let n = 0; for (let i = 0; i < d.length; i += 4) if (%s) n++; return n;""" % band
    assert "band" not in d.find_element(By.ID, "stress-info").text
    no_band = d.execute_script(count)
    # an ensemble's samples (a later issue): sxy with its standard error, as the gateway
    # forwards them; the page must draw the band around sxy (#1f77b4 at 25% on white)
    d.execute_script("""
        const f = dashboard.fields, rows = [], s0 = dashboard.stats().lastStep + 1,
              g0 = dashboard.cols.strain[dashboard.cols.strain.length - 1] + 1;
        for (let k = 0; k < 400; k++) {
          const r = f.map(() => null);
          r[f.indexOf('step')] = s0 + k; r[f.indexOf('time')] = k; r[f.indexOf('strain')] = g0 + 0.1 * k;
          r[f.indexOf('sxy')] = 0.05; r[f.indexOf('sxy_se')] = 0.05;
          rows.push(r);
        }
        dashboard.addRows(rows);""")
    WebDriverWait(d, WAIT).until(lambda drv: "band" in drv.find_element(By.ID, "stress-info").text)
    WebDriverWait(d, WAIT).until(lambda drv: drv.execute_script(count) > no_band + 1000)
    shot(d, "band")
    # a long trace is drawn decimated to the canvas width: at most 4 path points per pixel
    # column and series, however many samples (sxy, sxx, syy here)
    d.execute_script("""
        const f = dashboard.fields, rows = [], s0 = dashboard.stats().lastStep + 1,
              g0 = dashboard.cols.strain[dashboard.cols.strain.length - 1] + 1;
        for (let k = 0; k < 30000; k++) {
          const r = f.map(() => null);
          r[f.indexOf('step')] = s0 + k; r[f.indexOf('time')] = k; r[f.indexOf('strain')] = g0 + 1e-3 * k;
          r[f.indexOf('sxy')] = Math.sin(k); r[f.indexOf('sxx')] = Math.cos(k); r[f.indexOf('syy')] = 0.5;
          rows.push(r);
        }
        dashboard.addRows(rows);""")
    width = d.execute_script("return document.getElementById('stress').width")
    until(d, lambda s: s["plotPoints"] > 3 * 10000 and 0 < s["plotDrawn"] <= 4 * 3 * width,
          "the long trace drawn with at most 4 points per column")


# A Plot on a canvas of its own in the page, fed by hand: what it draws, and when.
PLOT_JS = r"""
const [op, arg] = arguments;
if (op === "new") {
  const cv = document.createElement("canvas"); cv.width = 520; cv.height = 300;
  window.__plots = window.__plots || {};
  window.__plots[arg] = {plot: new Plot(cv, "x", "y"), x: [], y: [], band: []};
  return null;
}
const P = window.__plots[arg.name];
if (op === "add") {
  for (const [x, y, e] of arg.points) { P.x.push(x); P.y.push(y); P.band.push(e === undefined ? null : e); }
  return null;
}
if (op === "invalidate") { P.plot.invalidate(); return null; }
if (op === "log") { P.plot.logY = arg.log; return null; }
if (op === "draw") {
  P.plot.draw([{name: "s", colour: "#1f77b4", x: P.x, y: P.y, band: arg.band ? P.band : null, width: 1.6}]);
  return Object.assign({}, P.plot.stats, {view: P.plot.view, points: P.plot.points});
}
if (op === "pixels") {  // the canvas' RGB, row by row
  const c = P.plot.canvas, d = c.getContext("2d").getImageData(0, 0, c.width, c.height).data, out = [];
  for (let i = 0; i < d.length; i += 4) out.push(d[i], d[i + 1], d[i + 2]);
  return out;
}
"""


def plot(d, op, arg):
    return d.execute_script(PLOT_JS, op, arg)


def test_plot_decimates_keeps_spikes_and_redraws_only_what_changed(env):
    """The stress plot's decimation to pixel columns keeps a one-sample spike among 20 000
    samples; a draw with nothing new repaints nothing; new samples repaint a strip of the last
    columns, and the strips add up to the same picture as one full draw of all the samples;
    samples past the y scale rescale (a full redraw)."""
    d = env["d"]
    n, spike = 20000, 17345
    pts = [[i * 1e-3, 0.0] for i in range(n)]
    pts[spike][1] = 0.9
    plot(d, "new", "a")
    plot(d, "add", {"name": "a", "points": pts[:17000]})
    st = plot(d, "draw", {"name": "a"})
    assert (st["full"], st["strips"], st["idle"]) == (1, 0, 0)
    view = st["view"]
    w, h = 520, 300
    m = {"l": 62, "r": 10, "t": 8, "b": 34}
    pw, ph = w - m["l"] - m["r"], h - m["t"] - m["b"]

    def at(px_x, value):  # the canvas pixel of (x, value) in this view
        return (round(m["l"] + (px_x - view["x0"]) / (view["x1"] - view["x0"]) * pw),
                round(m["t"] + ph - (value - view["y0"]) / (view["y1"] - view["y0"]) * ph))

    def blue(px, x, y):  # the series' colour (#1f77b4, antialiased on white) at or next to (x, y)
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                k = 3 * ((y + dy) * w + x + dx)
                r, g, b = px[k:k + 3]
                if b - r > 60:
                    return True
        return False

    before = plot(d, "pixels", {"name": "a"})
    # nothing new: nothing repainted
    st = plot(d, "draw", {"name": "a"})
    assert (st["full"], st["strips"], st["idle"]) == (1, 0, 1)
    assert plot(d, "pixels", {"name": "a"}) == before
    # the rest, with the spike, in chunks: strips only (the scales had room), and the spike is there
    for a in range(17000, n, 1000):
        plot(d, "add", {"name": "a", "points": pts[a:a + 1000]})
        st = plot(d, "draw", {"name": "a"})
        assert st["view"] == view
        assert st["stripPx"] < pw
    assert (st["full"], st["strips"]) == (1, 3), st
    inc = plot(d, "pixels", {"name": "a"})
    x, y_top = at(pts[spike][0], 0.9)
    y_top += 2  # (just under its tip)
    assert blue(inc, x, y_top), "the one-sample spike is drawn"
    assert not blue(inc, at(pts[spike - 2000][0], 0)[0], y_top), "and only where it is"
    # the same samples drawn at once on the same scales: the same picture, pixel for pixel
    # (almost: antialiasing)
    plot(d, "new", "b")
    plot(d, "add", {"name": "b", "points": pts[:17000]})
    plot(d, "draw", {"name": "b"})
    plot(d, "add", {"name": "b", "points": pts[17000:]})
    plot(d, "invalidate", {"name": "b"})
    st_b = plot(d, "draw", {"name": "b"})
    assert st_b["view"] == view and (st_b["full"], st_b["strips"]) == (2, 0)
    once = plot(d, "pixels", {"name": "b"})
    differ = sum(1 for i in range(0, len(once), 3) if max(abs(p - q) for p, q in zip(once[i:i + 3], inc[i:i + 3])) > 24)
    assert differ <= 20, differ
    # sparse samples (the lines between them span many columns), added one by one: the
    # strips still add up to one full draw's picture
    sparse = [[k, (k * 7919 % 11) / 10] for k in range(8)] + [[7.3, 0.2], [7.6, 0.8], [8.0, 0.3], [8.5, 0.6]]
    for name in ("c", "e"):
        plot(d, "new", name)
        plot(d, "add", {"name": name, "points": sparse[:8]})
        plot(d, "draw", {"name": name})
    for p in sparse[8:]:
        plot(d, "add", {"name": "c", "points": [p]})
        st_c = plot(d, "draw", {"name": "c"})
    plot(d, "add", {"name": "e", "points": sparse[8:]})
    plot(d, "invalidate", {"name": "e"})
    st_e = plot(d, "draw", {"name": "e"})
    assert st_c["view"] == st_e["view"] and st_c["strips"] == 4 and st_e["strips"] == 0, (st_c, st_e)
    inc, once = plot(d, "pixels", {"name": "c"}), plot(d, "pixels", {"name": "e"})
    differ = sum(1 for i in range(0, len(once), 3) if max(abs(p - q) for p, q in zip(once[i:i + 3], inc[i:i + 3])) > 24)
    assert differ <= 20, differ
    # a sample above the y scale: a new scale, a full redraw
    plot(d, "add", {"name": "a", "points": [[n * 1e-3, 5.0]]})
    st = plot(d, "draw", {"name": "a"})
    assert st["full"] == 2 and st["view"]["y1"] >= 5.0 and st["view"] != view
    # a log scale: the samples read again, only the positive ones drawable, the scale in decades
    plot(d, "log", {"name": "a", "log": True})
    st = plot(d, "draw", {"name": "a"})
    assert st["full"] == 3 and st["points"] == 2 and st["view"]["logY"], st
    assert st["view"]["y0"] <= math.log10(0.9) and st["view"]["y1"] >= math.log10(5.0)
    plot(d, "log", {"name": "a", "log": False})
    assert plot(d, "draw", {"name": "a"})["points"] == n + 1


def test_reconnects_after_gateway_restart(env):
    d = env["d"]
    gw = env["gw"]
    gw.stop()
    until(d, lambda s: s["ws"] != "open" and "reconnecting" in s["banner"], "the page says it reconnects")
    shot(d, "reconnecting")
    env["gw"] = Gateway(gw.endpoint, gw.port, gw.extra_args).start()
    st = until(d, lambda s: s["ws"] == "open" and s["reconnects"] >= 1, "the page reconnected")
    assert st["banner"] in ("reconnected to the gateway", "live")
    f0 = st["framesDrawn"]
    until(d, lambda s: s["framesDrawn"] > f0 + 2, "frames flow again")


def test_reconnects_after_server_restart(env):
    d, srv = env["d"], env["srv"]
    env["c"].close()
    # the same ports again (the server reports IPv4-mapped addresses; bind loopback)
    control, stream = ("tcp://127.0.0.1:" + ep.rsplit(":", 1)[1] for ep in (srv.control, srv.stream))
    srv.stop()
    until(d, lambda s: s["serverOk"] is False and "server not answering" in s["banner"],
          "the page says the server is gone")
    srv2 = LocalServer(scene=SCENE, extra_args=["--control", control, "--stream", stream])
    srv2.start()
    env["srv"] = srv2
    assert [ep.rsplit(":", 1)[1] for ep in (srv2.control, srv2.stream)] == \
        [ep.rsplit(":", 1)[1] for ep in (control, stream)]
    env["c"] = Client(control, timeout=10)
    until(d, lambda s: s["serverOk"] is True, "the page sees the server again")
    WebDriverWait(d, WAIT).until(lambda drv: "server restarted" in drv.find_element(By.ID, "events").text)
    step = env["c"].status()["step"]
    until(d, lambda s: s["frameStep"] is not None and s["frameStep"] <= step + 10 ** 6 and s["framesDrawn"] > 0
          and s["samples"] > 0 and d.execute_script("return dashboard.cols.step[0]") < step,
          "the new server's frames and samples")


# One meson test per group (tests/dashboard/meson.build: DASHBOARD_GROUP), each with its own
# server, gateway and browser, so that no single time bound covers every browser test (on a
# machine loaded to 40, all eleven in one took more than its 600 s). Without the variable:
# all, in file order. Every test is in exactly one group.
GROUPS = {
    "view": ("test_tissue_drawn_from_snapshots", "test_tissue_by_shape_index_and_periodic_images",
             "test_stress_plot_grows_with_the_servers_samples",
             "test_a_slow_page_gets_fewer_frames_and_the_server_builds_only_those",
             "test_error_band_only_when_samples_carry_sxy_se",
             "test_plot_decimates_keeps_spikes_and_redraws_only_what_changed"),
    "controls": ("test_typed_value_and_slider_reach_the_server", "test_invalid_values_show_the_servers_words",
                 "test_pause_step_resume", "test_protocol_record_checkpoint"),
    "restarts": ("test_second_browser_sees_the_same_state", "test_reconnects_after_gateway_restart",
                 "test_reconnects_after_server_restart"),
}
_ALL = sorted(n for n in list(globals()) if n.startswith("test_"))
assert sorted(n for g in GROUPS.values() for n in g) == _ALL, "a test in no group, or in two"
if os.environ.get("DASHBOARD_GROUP"):
    for _n in set(_ALL) - set(GROUPS[os.environ["DASHBOARD_GROUP"]]):
        del globals()[_n]
