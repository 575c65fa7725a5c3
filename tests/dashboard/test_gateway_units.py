"""The gateway's frame-rate rule (clients/dashboard/dashboard adapted_fps) on made-up host
loads and drawing times: no browser, no server."""
import importlib.machinery
import importlib.util
import os

HERE = os.path.dirname(os.path.abspath(__file__))
PATH = os.path.join(os.path.dirname(os.path.dirname(HERE)), "clients", "dashboard", "dashboard")
loader = importlib.machinery.SourceFileLoader("dashboard_gateway", PATH)
spec = importlib.util.spec_from_loader(loader.name, loader)
gw = importlib.util.module_from_spec(spec)
loader.exec_module(gw)


def run(steps, fps=30.0, headroom=0.1, idle=None, draw_s=None, **kw):
    why = None
    out = []
    for _ in range(steps):
        fps, why = gw.adapted_fps(fps, 30.0, idle, headroom, draw_s, why, **kw)
        out.append((fps, why))
    return out


def test_short_host_cpu_lowers_the_rate_to_the_floor():
    out = run(20, idle=0.05)
    assert out[0] == (30.0 * 0.7, "host CPU short")
    assert all(b[0] < a[0] for a, b in zip(out, out[1:]) if a[0] > gw.HOST_MIN_FPS)
    # by default to a rate at which the tissue still moves, not a crawl
    assert gw.HOST_MIN_FPS == 5.0 and out[-1] == (5.0, "host CPU short")
    assert run(20, idle=0.05, min_fps=1.0)[-1] == (1.0, "host CPU short")  # --min-fps 1


def test_the_host_floor_does_not_raise_a_page_that_draws_slower():
    # a page drawing 2 frames/s on a short host: held at what it draws, not raised to the floor
    fps, why = gw.adapted_fps(30.0, 30.0, 0.9, 0.1, 0.5, None)
    assert (fps, why) == (2.0, "the page draws 2.0 frames/s")
    fps, why = gw.adapted_fps(fps, 30.0, 0.05, 0.1, 0.5, why)
    assert fps == 2.0
    # and a --fps below the floor is the floor
    assert gw.adapted_fps(3.0, 3.0, 0.0, 0.1, None, None) == (3.0, None)


def test_the_rate_holds_between_one_and_two_headrooms_and_recovers_above():
    fps, why = run(5, idle=0.05)[-1]
    assert gw.adapted_fps(fps, 30.0, 0.15, 0.1, None, why) == (fps, why)  # held, reason kept
    back = run(30, fps=fps, idle=0.5)
    assert back[0][0] == fps * 1.25 and back[0][1] is None
    assert back[-1] == (30.0, None)


def test_a_slow_page_gets_the_rate_it_draws():
    fps, why = gw.adapted_fps(30.0, 30.0, 0.9, 0.1, 0.25, None)
    assert fps == 4.0 and why == "the page draws 4.0 frames/s"
    # a page that keeps up is not held back; headroom 0 ignores the host
    assert gw.adapted_fps(30.0, 30.0, 0.9, 0.1, 0.01, None) == (30.0, None)
    assert gw.adapted_fps(30.0, 30.0, 0.0, 0.0, None, None) == (30.0, None)


def test_host_cpu_reads_proc_stat():
    a = gw.host_cpu()
    assert a is not None and 0 <= a[0] <= a[1]

def test_stress_stride_keeps_about_the_cap_and_does_not_flap():
    assert gw.stress_stride(1500, 200) == 8  # 187 rows/s kept
    assert gw.stress_stride(150, 200) == 1 and gw.stress_stride(1500, 0) == 1  # 0: all
    # at a boundary the stride holds: down only once half of it keeps under 0.7 of the cap
    assert gw.stress_stride(1000, 200, 8) == 8      # 125/s; at 4 it would be 250/s
    assert gw.stress_stride(500, 200, 8) == 4       # 62/s at 8; 125/s at 4
    assert gw.stress_stride(1700, 200, 8) == 16     # over the cap: up at once
    assert gw.stress_stride(0, 200, 8) == 1         # a paused server: all of what comes


def test_batch_topic_is_the_servers_form():
    # PROTOCOL.md: exactly batch:<ms>ms:<k>x, plain decimals
    assert gw.batch_topic(8) == b"batch:50ms:8x"
    assert gw.batch_topic(1, 200) == b"batch:200ms:1x"


def test_min_fps_above_fps_is_a_usage_error(capsys):
    # the host-CPU rule's floor above the pages' most frames a second made no sense and was
    # taken as given (the floor silently above the cap)
    for argv in (["--fps", "10", "--min-fps", "20"], ["--min-fps", "31"]):
        try:
            gw.parse_args(argv)
        except SystemExit as e:
            assert e.code == 2
        else:
            raise AssertionError("%s accepted" % argv)
        err = capsys.readouterr().err
        assert "--min-fps" in err and "above --fps" in err, err
    _, args = gw.parse_args(["--fps", "10", "--min-fps", "10"])  # equal is fine
    assert args.min_fps == args.fps == 10
