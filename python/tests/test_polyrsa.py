"""The Python package against the CLI (issue 24): the same arguments give the same packing bit for
bit, bad input is ValueError, Ctrl-C is KeyboardInterrupt with a state that resume continues,
the GIL is released while packing. Runs on the CPU emulation (no GPU in CI)."""

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import polyrsa

REPO = Path(__file__).resolve().parents[2]


def cli():
    """The polyrsa binary `cargo test` (or `cargo build`) made: these tests compare with it."""
    candidates = [os.environ.get("POLYRSA_BIN")] + [
        str(REPO / "target" / profile / "polyrsa") for profile in ("release", "debug")
    ]
    for candidate in candidates:
        if candidate and os.path.isfile(candidate):
            return candidate
    pytest.fail("no polyrsa binary: build it (cargo build) or set POLYRSA_BIN")


def run_cli(*arguments):
    done = subprocess.run([cli(), *arguments], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    return done


def csv_columns(path):
    table = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return table[:, 0], table[:, 1], table[:, 2], table[:, 3]


def test_pack_equals_the_cli_bit_for_bit(tmp_path):
    out = tmp_path / "cli"
    run_cli("run", "--backend", "cpu", "--world", "30", "--seed", "4", "--quiet", "--out", str(out))
    p = polyrsa.pack(world=30, seed=4, backend="cpu")
    x, y, angle, t = csv_columns(out / "packing.csv")
    for mine, theirs in ((p.x, x), (p.y, y), (p.angle, angle), (p.time, t)):
        assert mine.dtype == np.float64
        assert np.array_equal(mine, theirs)
    record = json.loads((out / "results.json").read_text())["runs"][0]
    assert p.theta == record["summary"]["density"]
    assert p.saturated and record["summary"]["saturated"]
    assert p.box == (30.0, 30.0)
    assert p.shape.shape == (2, 3)
    assert len(p) == record["summary"]["fig_num"]
    assert "925 shapes" in repr(p) and "saturated" in repr(p)


def test_polydisk_as_a_list_or_the_cli_string_and_rectangular_worlds(tmp_path):
    out = tmp_path / "cli"
    text = "2 xy -0.25 0 0.25 0.25 0 0.25"
    run_cli("run", "--backend", "cpu", "--world", "24x12", "--polydisk", text, "--seed", "2",
            "--quiet", "--out", str(out))
    a = polyrsa.pack(polydisk=text, world=(24, 12), seed=2, backend="cpu")
    b = polyrsa.pack(polydisk=[(-0.25, 0, 0.25), (0.25, 0, 0.25)], world=(24, 12), seed=2,
                     backend="cpu")
    x, y, _, _ = csv_columns(out / "packing.csv")
    assert np.array_equal(a.x, x) and np.array_equal(a.y, y)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.angle, b.angle)
    assert a.box[0] == 2 * a.box[1]


def test_bad_input_raises_value_error_with_the_cli_message():
    with pytest.raises(ValueError, match="world"):
        polyrsa.pack(world=1, backend="cpu")
    with pytest.raises(ValueError, match="unknown builtin shape"):
        polyrsa.pack("no-such-shape", backend="cpu")
    with pytest.raises(ValueError, match="backend"):
        polyrsa.pack(backend="tpu")
    with pytest.raises(ValueError, match="polydisk"):
        polyrsa.pack(polydisk=[(0, 0)], backend="cpu")
    with pytest.raises(ValueError, match="not both"):
        polyrsa.pack("disk", polydisk="1 xy 0 0 1", backend="cpu")
    with pytest.raises(ValueError, match="threshold|--threshold"):
        polyrsa.pack(world=10, threshold=1.5, backend="cpu")
    with pytest.raises(ValueError, match="collectors"):
        next(polyrsa.series(collectors=0, backend="cpu"))
    with pytest.raises(ValueError, match="collectors"):
        next(polyrsa.series(backend="cpu"))


def test_out_writes_the_cli_folder_and_read_and_series_agree(tmp_path):
    one = tmp_path / "one"
    p = polyrsa.pack(world=20, seed=7, backend="cpu", out=one)
    assert (one / "packing.csv").is_file() and (one / "results.json").is_file()
    again = polyrsa.read(one)
    assert np.array_equal(p.x, again.x) and again.seed == 7
    with pytest.raises(ValueError, match="holds"):
        polyrsa.pack(world=20, seed=7, backend="cpu", out=one)
    many = tmp_path / "many"
    run_cli("run", "--backend", "cpu", "--world", "20", "--collectors", "3", "--seed", "5",
            "--quiet", "--out", str(many))
    read = polyrsa.read(many)
    made = list(polyrsa.series(world=20, collectors=3, seed=5, backend="cpu"))
    assert [q.seed for q in read] == [5, 6, 7] == [q.seed for q in made]
    for a, b in zip(read, made):
        assert np.array_equal(a.x, b.x) and np.array_equal(a.time, b.time)


def test_save_writes_what_check_accepts(tmp_path):
    p = polyrsa.pack(world=20, seed=3, backend="cpu")
    folder = tmp_path / "saved"
    p.save(folder)
    checked = subprocess.run([cli(), "check", str(folder)], capture_output=True, text=True)
    assert checked.returncode == 0, checked.stdout + checked.stderr
    assert np.array_equal(polyrsa.read(folder).x, p.x)
    with pytest.raises(ValueError, match="holds a packing"):
        p.save(folder)


def test_analyze_gives_the_numbers_of_the_cli(tmp_path):
    many = tmp_path / "many"
    run_cli("run", "--backend", "cpu", "--world", "20", "--collectors", "4", "--quiet", "--out",
            str(many))
    mine = polyrsa.analyze(many)
    done = run_cli("analyze", str(many), "--json", "--no-pictures")
    theirs = json.loads(done.stdout)
    assert mine["theta"] == theirs["theta"]
    assert mine["packings"] == 4 and mine["saturated"] == 4
    table = np.loadtxt(many / "analysis" / theirs["g_r"], delimiter=",", skiprows=1, ndmin=2,
                       usecols=(0, 1, 2))
    assert np.allclose(mine["g_r"]["r"], table[:, 0], rtol=1e-12, atol=0)
    assert np.allclose(mine["g_r"]["g"], table[:, 2], rtol=1e-12, atol=0)
    assert len(mine["theta_t"]["t"]) == len(mine["theta_t"]["theta_mean"]) > 10
    # packings in memory analyse as their folders do
    packings = polyrsa.read(many)
    pooled = polyrsa.analyze(packings)
    assert pooled["theta"] == mine["theta"]
    assert np.array_equal(pooled["g_r"]["g"], mine["g_r"]["g"])


def test_the_gil_is_released_while_packing():
    ticks = 0
    result = {}

    def work():
        result["p"] = polyrsa.pack(world=120, seed=1, backend="cpu")

    worker = threading.Thread(target=work)
    worker.start()
    while worker.is_alive():
        ticks += 1
        time.sleep(0.001)
    worker.join()
    assert result["p"].saturated
    assert ticks > 20, ticks


def test_ctrl_c_raises_keyboard_interrupt_and_resume_finishes_the_packing(tmp_path):
    folder = tmp_path / "cut"
    code = (
        "import polyrsa, sys\n"
        f"polyrsa.pack(world=300, seed=9, backend='cpu', out={str(folder)!r})\n"
        "print('finished')\n"
    )
    child = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    # once the state file exists the packing has begun
    deadline = time.time() + 60
    while time.time() < deadline and not (folder / "state.bin").exists():
        time.sleep(0.05)
    assert (folder / "state.bin").exists(), "the packing did not start"
    time.sleep(0.5)
    started = time.time()
    child.send_signal(signal.SIGINT)
    stdout, stderr = child.communicate(timeout=60)
    assert time.time() - started < 10
    assert "finished" not in stdout, "the packing ended before the interrupt: make it larger"
    assert child.returncode != 0 and "KeyboardInterrupt" in stderr, stderr
    assert (folder / "state.bin").exists()
    resumed = polyrsa.resume(folder, backend="cpu")
    assert resumed.saturated
    whole = polyrsa.pack(world=300, seed=9, backend="cpu")
    assert np.array_equal(resumed.x, whole.x) and np.array_equal(resumed.time, whole.time)


def test_the_field_formats_from_python(tmp_path):
    p = polyrsa.pack(world=16, seed=2, backend="cpu", out=tmp_path / "run",
                     packing_format=["csv", "npy"])
    table = np.load(tmp_path / "run" / "packing.npy")
    assert table.shape == (len(p), 4) and np.array_equal(table[:, 0], p.x)
    saved = tmp_path / "saved"
    p.save(saved, format=["gsd", "xyz"])
    assert sorted(os.listdir(saved)) == ["packing.gsd", "packing.xyz", "results.json"]
    back = polyrsa.read(saved)
    assert np.array_equal(back.x, p.x) and np.array_equal(back.angle, p.angle)
    gsd_hoomd = pytest.importorskip("gsd.hoomd") if not os.environ.get("CI") else __import__(
        "gsd.hoomd", fromlist=["hoomd"])
    with gsd_hoomd.open(str(saved / "packing.gsd"), "r") as trajectory:
        frame = trajectory[0]
        assert frame.particles.N == len(p)
        shape = json.loads(frame.particles.type_shapes[0]) if isinstance(
            frame.particles.type_shapes[0], str) else frame.particles.type_shapes[0]
        assert shape["type"] == "SphereUnion" and len(shape["centers"]) == 2
    with pytest.raises(ValueError, match="format"):
        p.save(tmp_path / "other", format="pdb")
    with pytest.raises(ValueError, match="packing_format"):
        polyrsa.pack(world=10, backend="cpu", packing_format="npy")


def test_series_until_se_stops_where_the_cli_does(tmp_path):
    out = tmp_path / "cli"
    run_cli("run", "--backend", "cpu", "--world", "10", "--until-se", "0.006", "--collectors",
            "60", "--quiet", "--out", str(out))
    series = json.loads((out / "results.json").read_text())["series"]
    made = list(polyrsa.series(world=10, until_se=0.006, collectors=60, backend="cpu"))
    assert len(made) == series["collectors"] == series["packings"]
    assert series["until_se"]["reached"] is True
    assert [p.seed for p in made] == list(range(len(made)))
    for p in made:
        row = np.loadtxt(out / f"packing_{p.seed}.csv", delimiter=",", skiprows=1, ndmin=2)
        assert np.array_equal(p.x, row[:, 0])
    with pytest.raises(ValueError, match="until_se"):
        next(polyrsa.series(world=10, until_se=0, backend="cpu"))
    with pytest.raises(ValueError, match="upper bound"):
        next(polyrsa.series(world=10, until_se=0.01, collectors=5, backend="cpu"))


def test_boundary_free_and_wall_as_the_cli_and_their_density_profile(tmp_path):
    for boundary in ("free", "wall"):
        out = tmp_path / boundary
        run_cli("run", "--backend", "cpu", "--world", "16x10", "--boundary", boundary,
                "--collectors", "3", "--quiet", "--out", str(out))
        made = list(polyrsa.series(world=(16, 10), boundary=boundary, collectors=3,
                                   backend="cpu"))
        for seed, p in enumerate(made):
            x, y, angle, _ = csv_columns(out / f"packing_{seed}.csv")
            assert np.array_equal(p.x, x) and np.array_equal(p.angle, angle)
            assert p.boundary == boundary and boundary in repr(p)
        mine = polyrsa.analyze(out)
        theirs = json.loads(run_cli("analyze", str(out), "--json", "--no-pictures").stdout)
        assert mine["boundary"] == theirs["boundary"] == boundary
        table = np.loadtxt(out / "analysis" / theirs["density_profile"], delimiter=",",
                           skiprows=1, ndmin=2)
        assert np.allclose(mine["density_profile"]["theta_mean"], table[:, 2], rtol=1e-12)
    periodic = polyrsa.pack(world=10, backend="cpu")
    assert periodic.boundary == "periodic"
    assert "density_profile" not in polyrsa.analyze(periodic)
    with pytest.raises(ValueError, match="boundary"):
        polyrsa.pack(world=10, backend="cpu", boundary="torus")
