"""The dashboard gateway against a server running an ensemble (3 replicas): what a page is
sent carries the ensemble's standard error (sxy_se, drawn as the band; the page's drawing
of it is test_dashboard's test_error_band_only_when_samples_carry_sxy_se), the status its
replicas and steady estimate, and frames of replica 0. A plain WebSocket client."""
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(HERE)), "clients", "dashboard"))

from test_gateway_keys import has, page_session  # noqa: E402
from tissued_client.local import LocalServer  # noqa: E402

from headless import Gateway  # noqa: E402

SCENE = {"name": "dashboard-ensemble", "tissue": {"cells": 16, "seed": 2, "prepare": {"time": 0, "relax_time": 0}},
         "dynamics": {"shear_rate": 1e-3}, "protocol": [{"for": {"steps": 10 ** 10}}],
         "ensemble": {"replicas": 3}, "observe": {"every": 50, "snapshot_every": 500, "per_replica": True}}


def test_a_page_gets_the_ensembles_error_and_replicas():
    with LocalServer(scene=SCENE) as srv, Gateway(srv.control, extra_args=["--nice", "0"]) as gw:
        got = page_session(gw.url, [
            (None, lambda g: has("status", lambda m: m["server_ok"])(g) and has("frame")(g)
             and has("stress", lambda m: len(m["rows"]) > 2)(g)),
        ])
    hello = [m for m in got if m["type"] == "hello"][0]
    i_se, i_sxy = hello["fields"].index("sxy_se"), hello["fields"].index("sxy")
    rows = [r for m in got if m["type"] == "stress" for r in m["rows"]]
    assert all(r[i_se] is not None and r[i_se] > 0 and r[i_sxy] is not None for r in rows)
    st = [m for m in got if m["type"] == "status"][-1]["status"]
    assert st["replicas"] == 3 and "steady" in st
