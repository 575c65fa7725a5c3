"""The sweep tool through a real single-node Slurm, started here on 127.0.0.1 and
stopped at the end: munged as user munge with its own key and socket, slurmctld and
slurmd from a slurm.conf in a temporary directory (proctrack/linuxproc, task/none,
jobacct_gather/none, SlurmUser=root), free ports. A machine that cannot start Slurm
fails this test, naming why; it is never skipped.

Checks: a 6-point sweep run as a Slurm array gives recordings bit-identical to the local
executor's; a job killed mid-run (scancel) leaves its point interrupted, and the next
`run` resubmits and completes it, again identical to the local run."""
import json
import os
import shutil
import signal
import socket
import subprocess
import tempfile
import time

import pytest

from sweeplib import identical, results, sweep, tiny_spec

DAEMONS = ("munged", "slurmctld", "slurmd", "sbatch", "squeue", "scancel", "scontrol", "sinfo",
           "runuser")


# A loaded machine (tools/test's sanitizer runs, other suites at once) widens the waits'
# bounds, never what they wait for.
TIMEOUT_SCALE = float(os.environ.get("TD_TIMEOUT_SCALE", "1"))


def free_ports(n):
    """n distinct free TCP ports on 127.0.0.1 (all held open until all are chosen)."""
    socks = [socket.socket() for _ in range(n)]
    try:
        for s in socks:
            s.bind(("127.0.0.1", 0))
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()


def tail(path, n=3000):
    try:
        with open(path, errors="replace") as f:
            return "--- %s:\n%s" % (path, f.read()[-n:])
    except OSError as e:
        return "--- %s: %s" % (path, e)


def wait_for(cond, what, timeout=60.0, logs=(), show=None):
    """Poll cond() until it is true; on timeout fail with show() (what was seen last)
    and the tails of the log files."""
    timeout *= TIMEOUT_SCALE
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if cond():
            return
        time.sleep(0.1)
    seen = [show()] if show else []
    pytest.fail("slurm: %s within %.0f s\n%s" % (what, timeout, "\n".join(
        seen + [tail(p) for p in logs])))


class Cluster:
    def __init__(self):
        missing = [d for d in DAEMONS if not shutil.which(d) and not os.path.exists("/usr/sbin/" + d)]
        if missing:
            pytest.fail("cannot start Slurm: %s not installed (tools/setup installs slurm-wlm "
                        "and munge)" % ", ".join(missing))
        if os.geteuid() != 0:
            pytest.fail("cannot start Slurm: the test must run as root (SlurmUser=root, munged "
                        "as user munge)")
        self.dir = tempfile.mkdtemp(prefix="tissued-slurm-")
        os.chmod(self.dir, 0o755)  # munged (user munge) must reach its directory
        self.pids = []
        self.env = dict(os.environ, SLURM_CONF=os.path.join(self.dir, "slurm.conf"))
        self._munge()
        self._slurm()

    def path(self, *p):
        return os.path.join(self.dir, *p)

    def _munge(self):
        import pwd
        try:
            mu = pwd.getpwnam("munge")
        except KeyError:
            pytest.fail("cannot start Slurm: no user munge (install munge)")
        md = self.path("munge")
        os.mkdir(md, 0o711)
        with open(self.path("munge", "munge.key"), "wb") as f:
            f.write(os.urandom(1024))
        os.chmod(self.path("munge", "munge.key"), 0o400)
        for p in (md, self.path("munge", "munge.key")):
            os.chown(p, mu.pw_uid, mu.pw_gid)
        self.sock = self.path("munge", "munge.sock")
        p = subprocess.run(
            ["runuser", "-u", "munge", "--", "munged", "--socket=" + self.sock,
             "--key-file=" + self.path("munge", "munge.key"),
             "--pid-file=" + self.path("munge", "munged.pid"),
             "--log-file=" + self.path("munge", "munged.log"),
             "--seed-file=" + self.path("munge", "seed")],
            capture_output=True, text=True)
        if p.returncode != 0:
            pytest.fail("cannot start Slurm: munged failed (exit %d): %s" % (p.returncode, p.stderr))
        wait_for(lambda: os.path.exists(self.path("munge", "munged.pid")), "munged started",
                 logs=[self.path("munge", "munged.log")])
        self.pids.append(self.path("munge", "munged.pid"))

    def _slurm(self):
        host = socket.gethostname()
        for d in ("state", "spool", "log"):
            os.mkdir(self.path(d))
        cport, dport = free_ports(2)
        conf = """ClusterName=tdtest
SlurmctldHost={host}(127.0.0.1)
SlurmctldPort={cport}
SlurmdPort={dport}
AuthType=auth/munge
AuthInfo=socket={sock}
CredType=cred/munge
SlurmUser=root
SlurmdUser=root
StateSaveLocation={d}/state
SlurmdSpoolDir={d}/spool
SlurmctldPidFile={d}/slurmctld.pid
SlurmdPidFile={d}/slurmd.pid
SlurmctldLogFile={d}/log/slurmctld.log
SlurmdLogFile={d}/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
MpiDefault=none
SchedulerType=sched/builtin
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
ReturnToService=2
KillWait=2
MinJobAge=2
NodeName={host} NodeAddr=127.0.0.1 CPUs=2 State=UNKNOWN
PartitionName=debug Nodes=ALL Default=YES MaxTime=INFINITE State=UP
""".format(host=host, cport=cport, dport=dport, sock=self.sock, d=self.dir)
        with open(self.env["SLURM_CONF"], "w") as f:
            f.write(conf)
        logs = self.logs = [self.path("log", "slurmctld.log"), self.path("log", "slurmd.log")]
        for daemon, pid in (("slurmctld", "slurmctld.pid"), ("slurmd", "slurmd.pid")):
            p = subprocess.run([daemon, "-f", self.env["SLURM_CONF"]], capture_output=True,
                               text=True, env=self.env)
            if p.returncode != 0:
                pytest.fail("cannot start Slurm: %s failed (exit %d): %s" % (
                    daemon, p.returncode, p.stderr))
            wait_for(lambda: os.path.exists(self.path(pid)), "%s started" % daemon, logs=logs)
            self.pids.insert(0, self.path(pid))

        def idle():
            p = subprocess.run(["sinfo", "-h", "-o", "%T"], capture_output=True, text=True,
                               env=self.env)
            return p.returncode == 0 and "idle" in p.stdout
        wait_for(idle, "the node is idle", logs=logs)

    def stop(self):
        for pidfile in self.pids:  # slurmd, slurmctld, then munged
            try:
                with open(pidfile) as f:
                    pid = int(f.read().strip())
                os.kill(pid, signal.SIGTERM)
            except (OSError, ValueError):
                continue
            for _ in range(300):
                try:
                    os.kill(pid, 0)
                except OSError:
                    break
                time.sleep(0.05)
            else:
                os.kill(pid, signal.SIGKILL)
        shutil.rmtree(self.dir, ignore_errors=True)


@pytest.fixture(scope="module")
def cluster():
    c = Cluster()
    try:
        yield c
    finally:
        c.stop()


def squeue(cluster, job):
    """squeue's states of the job's tasks: a list ([] once slurmctld no longer knows the
    job), or None when squeue did not answer (a busy slurmctld times out: not 'gone')."""
    p = subprocess.run(["squeue", "-h", "-r", "-j", job, "-o", "%T"], capture_output=True,
                       text=True, env=cluster.env)
    if p.returncode == 0:
        return p.stdout.split()
    return [] if "Invalid job id" in p.stderr else None


def children(pid):
    """The pids whose parent is pid."""
    out = []
    for n in os.listdir("/proc"):
        try:
            with open("/proc/%s/stat" % n) as f:
                if int(f.read().rsplit(")", 1)[1].split()[1]) == pid:
                    out.append(int(n))
        except (OSError, ValueError, IndexError):
            pass
    return out


def proc_state(pid):
    """The one-letter state of a process (R, S, T, ...), or None when it is gone."""
    try:
        with open("/proc/%d/stat" % pid) as f:
            return f.read().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return None


def last_job(d):
    with open(os.path.join(d, "slurm", "jobs.json")) as f:
        return json.load(f)[-1]["job"]


def test_slurm_array_matches_local_bit_for_bit(tmp_path, cluster):
    spec = tiny_spec(tmp_path / "s.json")  # 3 rates x 2 seeds
    local, slurm = tmp_path / "local", tmp_path / "slurm"
    sweep("run", spec, "--dir", local, "-j", "2", "--quiet", check=True)
    p = sweep("run", spec, "--dir", slurm, "--executor", "slurm", "--per-task", "2",
              "--throttle", "2", "--wait", "300", check=True, env=cluster.env)
    assert "6 points in 3 array tasks" in p.stdout, p.stdout
    st = sweep("status", spec, "--dir", slurm, env=cluster.env)
    assert "6 points: 6 done" in st.stdout, st.stdout
    a, b = results(local), results(slurm)
    assert len(a) == 6 and identical(a, b)
    outs = [n for n in os.listdir(slurm / "slurm") if n.endswith(".out")]
    assert len(outs) == 3, outs  # one output per array task
    # nothing left to do: a second run submits nothing
    p = sweep("run", spec, "--dir", slurm, "--executor", "slurm", check=True, env=cluster.env)
    assert "nothing to submit" in p.stdout, p.stdout


def test_killed_job_is_resubmitted_and_completed(tmp_path, cluster):
    spec = tiny_spec(tmp_path / "k.json", rates=(1e-3,), seeds=(1,), measure=12.0)
    d = tmp_path / "d"
    sweep("run", spec, "--dir", d, "--executor", "slurm", check=True, env=cluster.env)
    job = last_job(d)
    pdir = d / "points" / os.listdir(d / "points")[0]

    def parts():
        return [n for n in os.listdir(pdir) if n.startswith("part-")]
    wait_for(lambda: parts(), "the array task started writing", timeout=120, logs=cluster.logs)
    # Freeze the job mid-run, so that it cannot finish between the checks below and the
    # kill (the point takes a few seconds; a `sweep status` alone takes seconds on a
    # loaded machine, and a point that completed before scancel stays "done").
    subprocess.run(["scontrol", "suspend", job], check=True, env=cluster.env)
    assert parts(), "the point's run ended before the job was suspended (too short a run?)"
    worker = int(parts()[0].rsplit("-", 1)[1].split(".")[0])  # part-HOST-PID.h5

    def frozen():  # the worker and its tissued run, both stopped (or gone: checked below)
        procs = [worker] + children(worker)
        return all(proc_state(p) in ("T", None) for p in procs)
    wait_for(frozen, "the suspended job's processes stopped", logs=cluster.logs,
             show=lambda: "worker %d: %s, children %s" % (worker, proc_state(worker), [
                 (c, proc_state(c)) for c in children(worker)]))
    run = children(worker)
    assert proc_state(worker) == "T" and run and proc_state(run[0]) == "T", \
        "the point's run ended before the job was suspended (too short a run?)"
    assert not (pdir / "run.h5").exists()
    st = sweep("status", spec, "--dir", d, env=cluster.env).stdout
    assert "1 running" in st, st
    subprocess.run(["scancel", job], check=True, env=cluster.env)
    wait_for(lambda: squeue(cluster, job) == [], "the cancelled job left the queue",
             logs=cluster.logs, show=lambda: "squeue: %s" % squeue(cluster, job))
    last = {}

    def interrupted():
        p = sweep("status", spec, "--dir", d, env=cluster.env)
        last["status"] = p.stdout + p.stderr
        return "1 interrupted" in p.stdout

    def seen():
        ps = subprocess.run(["ps", "-eo", "pid,ppid,stat,args"], capture_output=True, text=True)
        mine = [ln for ln in ps.stdout.splitlines() if str(pdir) in ln or str(d) in ln]
        return "last status:\n%s\npoint files: %s\nprocesses of this sweep: %s" % (
            last.get("status"), sorted(os.listdir(pdir)), mine or "none")
    wait_for(interrupted, "the killed point shows as interrupted (its claim released)",
             show=seen, logs=cluster.logs + sorted(str(p) for p in (d / "slurm").glob("*.out")))
    p = sweep("run", spec, "--dir", d, "--executor", "slurm", "--wait", "300", check=True,
              env=cluster.env)
    assert "1 points in 1 array tasks" in p.stdout, p.stdout
    assert last_job(d) != job
    assert "1 points: 1 done" in sweep("status", spec, "--dir", d, env=cluster.env).stdout
    ref = tmp_path / "ref"
    sweep("run", spec, "--dir", ref, "--quiet", check=True)
    assert identical(results(ref), results(d))
