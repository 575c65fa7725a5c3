"""Interrupt a running `tissued run` with SIGINT once its output flows (shared by the scene
and ensemble run tests)."""
import signal
import subprocess
import tempfile


def interrupt_run(args, stdin_text=None, timeout=60):
    """Start `args` (a tissued run command line), wait for its first line of output (the
    signal handlers are installed and the loop runs), send SIGINT, read the rest.
    Returns (returncode, stdout, stderr); the process is killed if it does not exit."""
    with tempfile.TemporaryFile(mode="w+") as errf:
        p = subprocess.Popen(args, stdin=subprocess.PIPE if stdin_text is not None else None,
                             stdout=subprocess.PIPE, stderr=errf, text=True)
        try:
            if stdin_text is not None:
                p.stdin.write(stdin_text)
                p.stdin.close()
            out = p.stdout.readline()
            p.send_signal(signal.SIGINT)
            out += p.stdout.read()
            p.wait(timeout=timeout)
        finally:
            if p.poll() is None:
                p.kill()
                p.wait()
        errf.seek(0)
        return p.returncode, out, errf.read()
