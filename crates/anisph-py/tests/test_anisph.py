"""The Python module against the command-line tool, scipy and pyamg (`.ci/run` runs these).

The CLI binary is ANISPH_BIN (default target/release/anisph of this workspace)."""

from __future__ import annotations

import _thread
import json
import os
import pathlib
import re
import subprocess
import threading
import time

import numpy as np
import pytest
import scipy.io
import scipy.sparse.linalg

import anisph

ROOT = pathlib.Path(__file__).resolve().parents[3]
CASES = ROOT / "cases"
BIN = os.environ.get("ANISPH_BIN", str(ROOT / "target" / "release" / "anisph"))
EXACT = "sin(pi*x)*cosh(y) + x*y^2"
TENSORS = {"D": [["1", "0"], ["0", "1/4"]], "N": [["13/16", "3*sqrt(3)/16"], ["3*sqrt(3)/16", "7/16"]]}


def cli(*args: str, cwd: pathlib.Path = ROOT) -> subprocess.CompletedProcess:
    return subprocess.run([BIN, *args], cwd=cwd, capture_output=True, text=True, check=True)


def test_version_schemes_kernels():
    assert re.fullmatch(r"\d+\.\d+\.\d+", anisph.__version__)
    names = [s["name"] for s in anisph.schemes()]
    assert "lukyanov-vuik" in names and "lv-tensor" in names and "seibold" in names
    assert sum(s["default"] for s in anisph.schemes()) == 1
    assert anisph.kernels()[0] == "cubic-spline"


def test_deck_errors_equal_the_cli(tmp_path):
    """The deck's uniform and weakly distorted rows at n = 20, 40, 80: Python = CLI to 1e-12."""
    out = tmp_path / "deck.json"
    cli("study", "deck", "--levels", "20,40,80", "--json", str(out), "-q")
    report = json.loads(out.read_text())
    weak = report["parameters"]["weak_jitter"]
    checked = 0
    for row in report["rows"]:
        if row["distribution"] == "uniform":
            jitter = None
        elif row["distribution"] == "weakly distorted":
            jitter = weak
        else:
            continue
        problem = anisph.Problem(tensor=TENSORS[row["tensor"]], exact=EXACT)
        for level in row["levels"]:
            cloud = anisph.lattice(level["n"], jitter=jitter, seed=report["parameters"]["seed"])
            r = anisph.discretise(cloud, problem).solve()
            for key, cli_value in (("p", level["err_p"]), ("u", level["err_u"])):
                assert abs(r.errors[key] - cli_value) <= 1e-12 * abs(cli_value), (row["tensor"], level["n"], key)
            checked += 1
    assert checked == 12


def test_matrix_equals_the_exported_one_and_scipy_pyamg_agree(tmp_path):
    case = CASES / "rotated_aniso_2d.toml"
    cli("solve", str(case), "--n", "30", "--out", str(tmp_path), "--export-matrix", "--no-monotone", "-q")
    exported = scipy.sparse.csr_array(scipy.io.mmread(tmp_path / "rotated_aniso_2d_A.mtx"))
    b_exported = np.asarray(scipy.io.mmread(tmp_path / "rotated_aniso_2d_b.mtx")).ravel()
    d = anisph.Case.from_toml(case).discretise(n=30)
    a, b = d.matrix()
    assert a.shape == exported.shape
    a.sort_indices()
    exported.sort_indices()
    assert np.array_equal(a.indptr, exported.indptr) and np.array_equal(a.indices, exported.indices)
    scale = np.abs(a.data).max()
    assert np.abs(a.data - exported.data).max() <= 1e-14 * scale
    assert np.abs(b - b_exported).max() <= 1e-14 * np.abs(b).max()
    # solved elsewhere: scipy's LU and pyamg on our matrix, against anisph's own solve
    p = d.solve(rtol=1e-12).p
    p_scipy = scipy.sparse.linalg.spsolve(a.tocsc(), b)
    pyamg = pytest.importorskip("pyamg")
    ml = pyamg.smoothed_aggregation_solver(a)
    p_pyamg = ml.solve(b, tol=1e-12, accel="gmres", maxiter=200)
    for other in (p_scipy, p_pyamg):
        assert np.abs(other - p[d.rows]).max() <= 1e-7 * np.abs(p).max()


def test_a_shuffled_cloud_gives_the_same_pressure_per_particle():
    base = anisph.lattice(24, jitter=0.2)
    points, volumes = base.points, base.volumes
    problem = anisph.Problem(tensor=[[1, 0.3], [0.3, 0.5]], exact="exp(x)*sin(y) + x*y")
    first = anisph.discretise(anisph.Cloud.from_arrays(points, volumes=volumes), problem).solve()
    perm = np.random.default_rng(3).permutation(len(points))
    shuffled = anisph.Cloud.from_arrays(points[perm], volumes=volumes[perm])
    second = anisph.discretise(shuffled, problem).solve()
    assert np.array_equal(second.fields["points"], points[perm])
    assert np.abs(second.p - first.p[perm]).max() <= 1e-10
    assert np.abs(second.u - first.u[perm]).max() <= 1e-10


def test_a_callable_tensor_and_its_formula_give_identical_matrices():
    cloud = anisph.lattice(16, jitter=0.1)
    formula = anisph.Problem(tensor=[["1 + x*x", "0.5*y"], ["0.5*y", "2 + y"]], source="1")

    def tensor(r):
        x, y = r[:, 0], r[:, 1]
        return np.stack([np.stack([1 + x * x, 0.5 * y], -1), np.stack([0.5 * y, 2 + y], -1)], -2)

    called = anisph.Problem(tensor=tensor, source=lambda r: np.ones(len(r)))
    for scheme in ("lukyanov-vuik", "lv-tensor", "brookshaw"):
        a1, b1 = anisph.discretise(cloud, formula, scheme=scheme).matrix()
        a2, b2 = anisph.discretise(cloud, called, scheme=scheme).matrix()
        assert (a1 != a2).nnz == 0 and np.array_equal(b1, b2), scheme


def test_input_errors_name_the_argument():
    good = np.random.default_rng(0).random((50, 2))
    with pytest.raises(anisph.InputError, match=r"`points` has shape \(50,\), expected \(N, D\)"):
        anisph.Cloud.from_arrays(good[:, 0])
    bad = good.copy()
    bad[7, 1] = np.nan
    with pytest.raises(anisph.InputError, match=r"`points`: row 7 is not finite"):
        anisph.Cloud.from_arrays(bad)
    with pytest.raises(anisph.InputError, match=r"`points`: not an array of numbers"):
        anisph.Cloud.from_arrays([["a", "b"], ["c", "d"]])
    with pytest.raises(anisph.InputError, match=r"`volumes` has shape \(49,\), expected \(50,\)"):
        anisph.Cloud.from_arrays(good, volumes=np.ones(49))
    cloud = anisph.lattice(10)
    with pytest.raises(anisph.InputError, match=r"`tensor` has shape \(5, 2, 2\), expected \(121, 2, 2\)"):
        anisph.discretise(cloud, anisph.Problem(tensor=np.ones((5, 2, 2)), source=1)).matrix()
    # the CLI's one-line messages, as exceptions
    with pytest.raises(anisph.InputError, match=r"scheme"):
        anisph.discretise(cloud, anisph.Problem(tensor=1, exact="x"), scheme="no-such-scheme").matrix()
    with pytest.raises(anisph.InputError, match=r"not positive definite|not SPD|positive"):
        anisph.discretise(cloud, anisph.Problem(tensor=[[1, 2], [2, 1]], exact="x")).matrix()
    with pytest.raises(anisph.InputError, match=r"point 3: volume = -1 must be positive"):
        vol = np.ones(50)
        vol[3] = -1
        anisph.discretise(anisph.Cloud.from_arrays(good, volumes=vol), anisph.Problem(tensor=1, source=1)).matrix()
    with pytest.raises(anisph.InputError, match=r"unknown option `tolerance`"):
        anisph.discretise(cloud, anisph.Problem(tensor=1, exact="x"), tolerance=1e-3)
    with pytest.raises(anisph.InputError, match=r"no `levels`"):
        anisph.Case.from_text('dimension = 1\n[domain]\nmin = [0.0]\nmax = [1.0]\n[particles]\nn = 10\n[problem]\nexact = "x"\ntensor = [[1]]\n').study()
    assert issubclass(anisph.InputError, ValueError) and issubclass(anisph.SolverError, RuntimeError)


def test_solver_errors_carry_iterations_and_residual():
    problem = anisph.Problem(tensor=[[1, 0], [0, 0.01]], exact="sin(3*x)*y")
    d = anisph.discretise(anisph.lattice(40), problem)
    with pytest.raises(anisph.SolverError, match="did not converge") as e:
        d.solve(solver="gmres", preconditioner="jacobi", rtol=1e-14, max_iterations=3)
    assert e.value.iterations == 3 and 0 < e.value.residual < 1


def test_results_are_what_a_user_reads():
    cloud = anisph.lattice(20, domain=([0, 0, 0], [1, 1, 2]), jitter=0.1)
    problem = anisph.Problem(tensor=[[1, 0, 0], [0, 2, 0], [0, 0, 0.5]], exact="x*y + z*z", boundary={"top": "neumann"})
    r = anisph.discretise(cloud, problem, scheme="lv-tensor", gradient="quadratic").solve()
    n = len(cloud.points)
    assert cloud.points.shape == (n, 3) and r.p.shape == (n,) and r.u.shape == (n, 3)
    assert r.iterations >= 1 and r.residual < 1e-8 and r.errors["p"] < 1e-6
    assert set(r.timings) == {"setup", "solve", "total"}
    assert set(KIND for KIND in r.fields["kind"]) == {0, 1, 2}


def test_the_afc_limiter_equals_the_cli(tmp_path):
    """limiter="afc" on the rotated 1000:1 case: Python = CLI to the bit, Picard steps and all,
    and the flux-corrected pressure has no undershoot (the linear one has)."""
    case = CASES / "rotated_aniso_2d.toml"
    out = tmp_path / "solve.json"
    cli("solve", str(case), "--n", "16", "--limiter", "afc", "--no-output", "--no-monotone", "--json", str(out))
    theirs = json.loads(out.read_text())["level"]
    ours = anisph.Case.from_toml(case).solve(n=16, limiter="afc")
    assert ours.level["limiter"]["picard_iterations"] == theirs["limiter"]["picard_iterations"] >= 2
    assert ours.level["limiter"]["residual"] == theirs["limiter"]["residual"]
    assert ours.p.min() >= 0.0
    assert anisph.Case.from_toml(case).solve(n=16).p.min() < -1e-5


def test_studies_equal_the_cli(tmp_path):
    case = CASES / "neumann_2d.toml"
    out = tmp_path / "study.json"
    cli("study", str(case), "--levels", "10,20", "--json", str(out), "-q")
    ours = anisph.Case.from_toml(case).study([10, 20])
    theirs = json.loads(out.read_text())
    for a, b in zip(ours.report["rows"], theirs["rows"]):
        assert a["alpha_p"] == pytest.approx(b["alpha_p"], rel=1e-12)
        for la, lb in zip(a["levels"], b["levels"]):
            assert la["err_p"] == pytest.approx(lb["err_p"], rel=1e-12)
            assert la["particles"] == lb["particles"]
    assert len(ours.rows) == 2 and {"n", "err_p", "alpha_p"} <= set(ours.rows[0])


def test_long_calls_release_the_gil():
    d = anisph.discretise(anisph.lattice(300), anisph.Problem(tensor=[[1, 0.2], [0.2, 0.4]], exact="x*y*y"))
    done = threading.Event()
    worker = threading.Thread(target=lambda: (d.solve(), done.set()))
    gaps, last = [], time.perf_counter()
    start = last
    worker.start()
    while not done.is_set():
        time.sleep(0.001)
        now = time.perf_counter()
        gaps.append(now - last)
        last = now
    worker.join()
    assert time.perf_counter() - start > 0.2, "the solve was too short to tell"
    assert max(gaps) < 0.1, f"the main thread waited {max(gaps):.2f} s: the GIL was held"


def test_ctrl_c_interrupts_a_long_solve():
    d = anisph.discretise(anisph.lattice(200), anisph.Problem(tensor=[[1, 0], [0, 1e-3]], exact="x*y"))
    timer = threading.Timer(0.5, _thread.interrupt_main)
    start = time.perf_counter()
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            d.solve(solver="gmres", preconditioner="jacobi", rtol=1e-14, max_iterations=10**7)
    finally:
        timer.cancel()
    assert time.perf_counter() - start < 10
    # and the next call runs
    assert anisph.discretise(anisph.lattice(8), anisph.Problem(tensor=1, exact="x")).solve().errors["p"] < 1e-8


def test_thread_count_changes_nothing_but_speed():
    problem = anisph.Problem(tensor=[[1, 0.3], [0.3, 0.5]], exact="exp(x)*y")
    cloud = anisph.lattice(60, jitter=0.2)
    before = anisph.threads()
    try:
        anisph.set_threads(1)
        assert anisph.threads() == 1
        one = anisph.discretise(cloud, problem).solve().p
        anisph.set_threads(2)
        two = anisph.discretise(cloud, problem).solve().p
    finally:
        anisph.set_threads(before)
    assert np.array_equal(one, two)
    with pytest.raises(anisph.InputError):
        anisph.set_threads(0)


def test_the_tutorial_runs_as_written(tmp_path, monkeypatch):
    text = (ROOT / "docs" / "python.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert len(blocks) >= 4
    monkeypatch.chdir(ROOT)
    monkeypatch.setenv("MPLBACKEND", "Agg")
    scope: dict = {}
    for block in blocks:
        exec(compile(block, "docs/python.md", "exec"), scope)


def test_wells_and_grid_media_equal_the_cli(tmp_path):
    """The quarter five-spot from its case file, and a well in the shipped grid medium given
    as keywords: the well pressure, the outflow per part and the balance equal the CLI's."""
    out = tmp_path / "five_spot.json"
    cli("solve", "cases/five_spot_2d.toml", "--n", "80", "--no-output", "--no-monotone", "--json", str(out), "-q")
    level = json.loads(out.read_text())["level"]
    r = anisph.Case.from_toml(ROOT / "cases" / "five_spot_2d.toml").solve(n=80)
    assert [w["name"] for w in r.wells] == ["injector"]
    assert r.wells[0]["pressure"] == pytest.approx(level["wells"][0]["pressure"], rel=1e-12)
    assert set(r.boundary_flow) == {"sides", "producer"}
    flow = {part["name"]: part["outflow"] for part in level["boundary_flow"]}
    assert r.boundary_flow["producer"] == pytest.approx(flow["producer"], rel=1e-9)
    assert r.balance == pytest.approx(level["balance"]["relative"], rel=1e-9)
    assert 0 < r.balance < 0.1

    grid = ROOT / "cases" / "media" / "five_spot_perm.npy"
    well = {"name": "w", "at": [0.5, 0.5], "rate": 1.0, "radius": 0.05}
    problem = anisph.Problem(tensor={"grid": grid}, dirichlet=0, wells=[well])
    r = anisph.discretise(anisph.lattice(40), problem).solve()
    case = tmp_path / "well.toml"
    case.write_text(
        "dimension = 2\n[domain]\nmin = [0.0, 0.0]\nmax = [1.0, 1.0]\n[particles]\nn = 40\n"
        f'[problem]\nsource = "0"\ndirichlet = "0"\ntensor = {{ grid = {json.dumps(str(grid))} }}\n'
        '[[problem.well]]\nname = "w"\nat = [0.5, 0.5]\nrate = 1.0\nradius = 0.05\n'
    )
    out = tmp_path / "well.json"
    cli("solve", str(case), "--no-output", "--no-monotone", "--json", str(out), "-q")
    level = json.loads(out.read_text())["level"]
    assert r.wells[0]["pressure"] == pytest.approx(level["wells"][0]["pressure"], rel=1e-12)
    assert r.wells[0]["pressure"] > 0 and r.wells[0]["particles"] == level["wells"][0]["particles"]
    with pytest.raises(anisph.InputError, match="wells"):
        anisph.Problem(tensor=1.0, wells=well)._tables(2, lambda: np.zeros((1, 2)))
    with pytest.raises(anisph.InputError, match="radius|well"):
        anisph.discretise(anisph.lattice(20), anisph.Problem(tensor=1.0, wells=[{"at": [0.5, 0.5], "rate": 1.0}])).solve()
