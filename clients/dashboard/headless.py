"""Run the dashboard without a person: the gateway as a subprocess, pages in headless
Chromium (Debian's chromium + chromium-driver + python3-selenium). Shared by the browser
tests (tests/dashboard) and the benchmark (bench/dashboard_bench.py).

    gw = Gateway("tcp://127.0.0.1:5555").start()     # gw.url, gw.port
    d = chromium(tmpdir); d.get(gw.url); stats(d)    # dashboard.stats() of the page
    d.quit(); gw.stop()
"""
import os
import select
import shutil
import subprocess
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
DASHBOARD = os.path.join(HERE, "dashboard")
CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync",
                  "--disable-dev-shm-usage")


class Gateway:
    """clients/dashboard/dashboard in a subprocess; start() waits (bounded) for the URL it
    prints. port 0: a free one (keep .port to restart it on the same one). script: another
    gateway (an older tree's clients/dashboard/dashboard, for a before/after bench)."""

    def __init__(self, endpoint, port=0, extra_args=(), script=DASHBOARD):
        self.endpoint, self.port, self.extra_args = endpoint, port, list(extra_args)
        self.script = script
        self.proc = None
        self.url = None

    def start(self, timeout=40):
        self.proc = subprocess.Popen(["/usr/bin/python3", self.script, "--listen", "127.0.0.1:%d" % self.port,
                                      "--endpoint", self.endpoint] + self.extra_args,
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        ready, _, _ = select.select([self.proc.stdout], [], [], timeout)
        line = self.proc.stdout.readline() if ready else ""
        if not line.startswith("dashboard: http://"):
            self.stop()
            raise RuntimeError("the gateway did not start: %r %s" % (line, self.stderr))
        self.url = line.split()[1]
        self.port = int(self.url.rstrip("/").rsplit(":", 1)[1])
        return self

    def stop(self):
        """Stop it (SIGTERM, then SIGKILL after 10 s); what it logged is in .stderr."""
        self.stderr = ""
        if self.proc is None:
            return
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.stderr = self.proc.stderr.read()
        self.proc.stdout.close()
        self.proc.stderr.close()
        self.proc = None

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()


def chromium(tmp, width=1440, height=1000):
    """A headless Chromium with a fresh profile under tmp (the machine may have no network)."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    o = webdriver.ChromeOptions()
    for a in CHROMIUM_FLAGS:
        o.add_argument(a)
    o.add_argument("--window-size=%d,%d" % (width, height))
    o.add_argument("--user-data-dir=" + tempfile.mkdtemp(prefix="chromium-", dir=tmp))
    driver = shutil.which("chromedriver") or "/usr/bin/chromedriver"
    return webdriver.Chrome(service=Service(driver), options=o)


def stats(d):
    """The page's dashboard.stats(): connection, frames, cells drawn, samples, state."""
    return d.execute_script("return dashboard.stats()")
