"""The side-by-side script's reading of Phantom's log and its .in rewrite
(tools/bench_phantom.py), on text in Phantom's formats (no Phantom binary needed).

Bounds: exact (integer counts and text)."""

from tool_modules import load_tool


def _tool():
    return load_tool("bench_phantom")


LOG = """\
> step 1 / 1 t = 0.5550600E-01 dt = 0.056 moved 10000 in 0.92 cpu-s < | np = 10000 |
 Since code start: 1 timesteps, wall: 0.75s cpu: 1.6s cpu/wall: 2.2
> step 30 / 32 t = 1.328675 dt = 0.0017 moved 3301 in 0.46 cpu-s <
> step 63 / 64 t = 1.331277 dt = 8.67E-04 moved 1 in 0.010 cpu-s <
 Since code start: 195 timesteps, wall: 50s cpu: 98s cpu/wall: 2.0
"""


def test_updates_and_steps_are_read_from_the_log(tmp_path):
    bp = _tool()
    log = tmp_path / "phantom.out"
    log.write_text(LOG)
    assert bp._phantom_updates(log) == 10000 + 3301 + 1
    assert bp._phantom_steps(log) == 195
    log.write_text(" Since code start: 3 timesteps\n")
    assert bp._phantom_updates(log) is None


def test_every_step_is_logged(tmp_path):
    bp = _tool()
    infile = tmp_path / "bb93.in"
    infile.write_text("               dtmax =    0.011101    ! time between dumps\n"
                      "            iverbose =           0    ! verboseness of log\n")
    bp._verbose_steps(infile)
    lines = infile.read_text().splitlines()
    assert lines[1].split("!")[0].split() == ["iverbose", "=", "1"]
    assert lines[0].startswith("               dtmax =    0.011101")
