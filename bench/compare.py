#!/usr/bin/env python3
"""anisph side by side with scipy/numpy/pyamg on the same particles and the same matrices.

    python3 bench/compare.py [--quick] [--sizes 1e6] [--json FILE] [--repeat 3] [--pairs 8] [--hypre]

Makes its own virtual environment (target/bench-venv, from bench/requirements.txt) and
re-runs itself inside it. Then, in one run on one machine:

1. builds anisph (release, default features) and runs
   `anisph bench --export-matrix DIR --export-format binary` at the size for dimensions 2 and 3
   (which writes the particles, both assembled systems and the timings); with `--hypre` it also
   builds the `hypre` feature into target/hypre and takes only the hypre rows from that binary
   (linked with OpenMPI, which keeps freed memory, anisph's own allocation-heavy phases ran up
   to 1.8x slower there in an earlier session);
2. on the exported particles: scipy cKDTree build + query_pairs (the neighbour search a Python
   user writes) and the numpy assembly of the same two-point SPH operator, 2D and 3D; in 2D
   also `--pairs` back-to-back pairs of `anisph bench --repeat 1` and the numpy assembly;
3. on the exported matrices: pyamg, Ruge-Stueben and smoothed aggregation, each with GMRES and
   BiCGStab to the same relative residual, best of the four, with OPENBLAS_NUM_THREADS=1
   (2D: the two-point and the full-scheme matrix; 3D: the two-point matrix);
4. STREAM triad bandwidth (bench/stream.c with gcc -fopenmp, 2 threads; numpy if no gcc);
5. the cost of fresh memory, at the start and at the end (bench/fresh_pages.c with gcc, 2
   threads: the time to take the page faults of a fresh 1 GiB region). The full-scheme
   assembly writes its matrix (0.8 GB at 1e6) to fresh pages, and this cost differs between
   machines: 3.7-4.1 us per 4 KiB page per thread on the AMD machine of run T
   (docs/performance.md), against about 1.2 us estimated from perf on the Xeon of runs I-S.

It prints and writes the ratios peer time / anisph time (> 1: anisph is faster):
{"ratios": {"neighbours_2d", "neighbours_3d", "assembly_2d", "assembly_3d", "assembly_2d_full",
"solve_2d", "solve_2d_full", "solve_3d", "spmv_fraction_of_triad", "assembly_2d_warm",
"assembly_2d_full_warm", "assembly_2d_cold", "assembly_2d_full_cold", "assembly_2d_full_factored",
"assembly_2d_full_factored_warm", "assembly_2d_full_factored_cold", "solve_2d_full_factored"},
...} plus the raw
timings (the warm and cold ones from back-to-back runs, `--pairs`: see paired_assembly);
with `--hypre` also "solve_2d_hypre", "solve_2d_full_hypre", "solve_3d_hypre" (hypre GMRES +
BoomerAMG time / anisph time, from `anisph bench`). For the full scheme anisph's time is the
faster of its two preconditioning strategies (AMG of the full matrix, or AMG of its spherical
part as preconditioner of GMRES on the full matrix); both are in the raw timings. The
"_factored" ratios are the full scheme with its deviatoric part kept as the product
Div M_D Grad (anisph::assembly::FactoredSystem): its assembly (the spherical part and the
deviatoric part's Dirichlet columns) and GMRES with the AMG of the spherical part on that
operator, against the same numpy two-point assembly and pyamg on the exported (multiplied-out)
full matrix.
"""
import argparse
import json
import os
import shutil
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
VENV = os.path.join(ROOT, "target", "bench-venv")


def in_venv():
    return os.path.realpath(sys.prefix) == os.path.realpath(VENV)


def ensure_venv():
    py = os.path.join(VENV, "bin", "python")
    if not os.path.exists(py):
        print(f"creating {VENV}", flush=True)
        subprocess.check_call([sys.executable, "-m", "venv", VENV])
    subprocess.check_call([py, "-m", "pip", "install", "-q", "-r",
                           os.path.join(ROOT, "bench", "requirements.txt")])
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    os.execve(py, [py] + sys.argv, env)


def median(ts):
    ts = sorted(ts)
    n = len(ts)
    return ts[n // 2] if n % 2 else 0.5 * (ts[n // 2 - 1] + ts[n // 2])


def timed(reps, f):
    ts, out = [], None
    for _ in range(reps):
        t = time.perf_counter()
        out = f()
        ts.append(time.perf_counter() - t)
    return out, median(ts)


def cubic(q, h, dim, np):
    sigma = {2: 10.0 / (7.0 * np.pi), 3: 1.0 / np.pi}[dim] / h ** dim
    w = np.where(q < 1.0, 1.0 - 1.5 * q * q + 0.75 * q ** 3, 0.25 * (2.0 - q) ** 3)
    dw = np.where(q < 1.0, -3.0 * q + 2.25 * q * q, -0.75 * (2.0 - q) ** 2)
    return np.where(q < 2.0, w, 0.0) * sigma, np.where(q < 2.0, dw, 0.0) * sigma / h


def numpy_assembly(x, vol, bnd, h, pairs, np, sp):
    """The two-point (Cleary-Monaghan) operator with the same mobility as anisph's two-point
    benchmark, m = 1 + 0.5 sin(2x + y), harmonic mean, the particles' own volumes, and the
    Dirichlet columns moved out (rows of the unknowns only), as a Python user would write it."""
    n, dim = x.shape
    i = pairs[:, 0].astype(np.int64)
    j = pairs[:, 1].astype(np.int64)
    rij = x[i] - x[j]
    r = np.sqrt(np.einsum("ij,ij->i", rij, rij))
    _, dw = cubic(r / h, h, dim, np)
    m = 1.0 + 0.5 * np.sin(2.0 * x[:, 0] + (x[:, 1] if dim > 1 else 0.0))
    mij = 2.0 * m[i] * m[j] / (m[i] + m[j])
    f = -2.0 * mij * dw / r
    rows = np.concatenate([i, j])
    cols = np.concatenate([j, i])
    vals = np.concatenate([vol[j] * f, vol[i] * f])
    diag = np.bincount(rows, vals, n)
    unknown = ~bnd
    index = np.cumsum(unknown) - 1
    keep = unknown[rows] & unknown[cols]
    a = sp.csr_matrix((-vals[keep], (index[rows[keep]], index[cols[keep]])),
                      shape=(unknown.sum(), unknown.sum()))
    return a + sp.diags(diag[unknown])


def bench_command(binary, size, dim, repeat, tolerance, json_file):
    """`anisph bench` at one size and dimension, writing its JSON to `json_file`."""
    return [binary, "bench", "--sizes", str(size), "--dims", str(dim), "--repeat", str(repeat),
            "--tolerance", str(tolerance), "--json", json_file]


def paired_assembly(a, anisph, size, assemble):
    """The 2D assembly ratios from back-to-back runs, `a.pairs` pairs of one `anisph bench
    --repeat 1` (its two-point and full-scheme assembly times) and one numpy assembly
    (`assemble()`), the one or the other first in turn: O N N O O N ... Each run is classed by
    the run just before it. "warm" compares numpy after numpy with anisph after anisph, "cold"
    numpy after anisph with anisph after numpy (medians of each class). On this virtual
    machine the class matters: measured (runs M-S in docs/performance.md), numpy's 10^6
    assembly took 2.2-5.3 s after itself and 5.5-8.5 s right after an `anisph bench` process
    (freed pages go back to the host, free page reporting, and are slow to come back), while anisph's
    full-scheme assembly took 0.75-1.19 s and 0.76-1.04 s."""
    out = os.path.join(a.workdir, "anisph_bench_paired.json")

    def ours():
        os.sync()
        subprocess.check_call(bench_command(anisph, size, 2, 1, a.tolerance, out)
                              + ["--full", "spherical", "--no-locality"], stdout=subprocess.DEVNULL)
        r = json.load(open(out))["rows"][0]
        return {"side": "anisph", "two_point_seconds": r["assembly_two_point_seconds"],
                "full_seconds": r["assembly_full_seconds"],
                "factored_seconds": r["assembly_full_factored_seconds"]}

    def peer():
        os.sync()
        t = time.perf_counter()
        assemble()
        return {"side": "numpy", "seconds": time.perf_counter() - t}
    print(f"  paired runs: anisph bench --repeat 1 and the numpy assembly, {a.pairs} pairs, "
          "in the order O N N O O N ...", flush=True)
    runs, before = [], None
    for k in range(2 * a.pairs):
        r = ours() if (k + 1) % 4 in (0, 1) else peer()
        r["after"] = before
        before = r["side"]
        runs.append(r)
        t = (f"two-point {r['two_point_seconds']:.3f} s, full {r['full_seconds']:.3f} s, "
             f"factored {r['factored_seconds']:.3f} s"
             if r["side"] == "anisph" else f"{r['seconds']:.3f} s")
        print(f"    {k + 1:2}. {r['side']:<6} after {r['after'] or '-':<6} {t}", flush=True)

    def med(side, after, key):
        v = [r[key] for r in runs if r["side"] == side and r["after"] == after]
        return median(v) if v else None
    res = {"runs": runs}
    for state, (n_after, o_after) in (("warm", ("numpy", "anisph")), ("cold", ("anisph", "numpy"))):
        t_np = med("numpy", n_after, "seconds")
        two, full = med("anisph", o_after, "two_point_seconds"), med("anisph", o_after, "full_seconds")
        fac = med("anisph", o_after, "factored_seconds")
        if t_np is None or two is None:
            print(f"  {state}: too few pairs for both sides", flush=True)
            continue
        res[state] = {"numpy_seconds": t_np, "anisph_two_point_seconds": two,
                      "anisph_full_seconds": full, "assembly_2d": t_np / two,
                      "assembly_2d_full": t_np / full, "anisph_full_factored_seconds": fac,
                      "assembly_2d_full_factored": t_np / fac}
        print(f"  {state}: numpy {t_np:.3f} s, anisph two-point {two:.3f} s, full {full:.3f} s, "
              f"factored {fac:.3f} s: ratios {t_np / two:.2f}, {t_np / full:.2f}, {t_np / fac:.2f}",
              flush=True)
    return res


def pyamg_best(a, b, tol, reps, pyamg, sla, np):
    results = {}
    nb = np.linalg.norm(b)
    for amg in ("rs", "sa"):
        for acc in ("gmres", "bicgstab"):
            times, its, res = [], [], []
            for _ in range(reps):
                t = time.perf_counter()
                ml = (pyamg.ruge_stuben_solver(a) if amg == "rs"
                      else pyamg.smoothed_aggregation_solver(a, symmetry="nonsymmetric"))
                m = ml.aspreconditioner(cycle="V")
                count = [0]

                def cb(*_):
                    count[0] += 1
                if acc == "gmres":
                    x, info = sla.gmres(a, b, rtol=tol, restart=50, maxiter=500, M=m, callback=cb,
                                        callback_type="pr_norm")
                else:
                    x, info = sla.bicgstab(a, b, rtol=tol, maxiter=500, M=m, callback=cb)
                times.append(time.perf_counter() - t)
                its.append(count[0])
                res.append(float(np.linalg.norm(b - a @ x) / nb))
            ok = max(res) <= 10 * tol
            results[f"{amg}-{acc}"] = {"seconds": median(times), "iterations": its,
                                       "residual": res, "converged": ok}
            print(f"    pyamg {amg}-{acc}: {median(times):.3f} s, iterations {its}, residual {max(res):.1e}",
                  flush=True)
    good = {k: v for k, v in results.items() if v["converged"]}
    best = min(good, key=lambda k: good[k]["seconds"]) if good else None
    return best, results


def run_c(name, flags, args):
    """Builds bench/NAME.c with gcc (-fopenmp and FLAGS) into target/bench-NAME, runs it with
    ARGS on 2 OpenMP threads and returns its output; None without gcc."""
    if not shutil.which("gcc"):
        return None
    src = os.path.join(ROOT, "bench", f"{name}.c")
    exe = os.path.join(ROOT, "target", f"bench-{name.replace('_', '-')}")
    subprocess.check_call(["gcc", *flags, "-fopenmp", src, "-o", exe])
    return subprocess.run([exe, *args], capture_output=True, text=True,
                          env=dict(os.environ, OMP_NUM_THREADS="2"), check=True).stdout


def triad_gbps(np):
    out = run_c("stream", ["-O3", "-march=native"], ["26", "20"])
    if out is not None:
        for line in out.splitlines():
            if line.startswith("triad"):
                return float(line.split("median")[1].split("GB/s")[0]), "stream.c, 2 threads"
    n = 1 << 25
    b_, c_, a_ = np.ones(n), np.ones(n), np.empty(n)
    _, t = timed(10, lambda: np.add(b_, np.multiply(c_, 3.0, out=a_), out=a_))
    return 24.0 * n / t / 1e9, "numpy, 1 thread"


def fresh_pages():
    """Median seconds and microseconds per 4 KiB page (per thread) to fault in a fresh 1 GiB
    region with 2 threads (bench/fresh_pages.c), or None without gcc."""
    out = run_c("fresh_pages", ["-O2"], ["1024", "5"])
    if out is None:
        return None
    for line in out.splitlines():
        if line.startswith("fresh"):
            f = line.split()
            return {"seconds_per_gib": float(f[2]), "us_per_page": float(f[4].lstrip("("))}
    raise RuntimeError(f"fresh_pages printed no 'fresh' line:\n{out}")


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="N = 1e5 (a few minutes)")
    p.add_argument("--sizes", type=float, default=1e6)
    p.add_argument("--size-3d", type=float, default=0.0,
                   help="N for 3D if not --sizes")
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument("--tolerance", type=float, default=1e-8)
    p.add_argument("--json", default="")
    p.add_argument("--workdir", default=os.path.join(ROOT, "target", "bench-compare"))
    p.add_argument("--pairs", type=int, default=8,
                   help="2D assembly: pairs of back-to-back runs of anisph bench and the numpy "
                        "assembly, in the order O N N O O N ... (3 or more for both the warm "
                        "and the cold ratios; 0: none)")
    p.add_argument("--hypre", action="store_true",
                   help="build anisph with the hypre feature and report anisph against BoomerAMG")
    a = p.parse_args()
    if not in_venv():
        ensure_venv()
    import numpy as np
    import scipy.io as sio
    import scipy.sparse as sp
    import scipy.sparse.linalg as sla
    import pyamg
    from scipy.spatial import cKDTree

    size = 1e5 if a.quick else a.sizes
    os.makedirs(a.workdir, exist_ok=True)
    build = ["cargo", "build", "--release", "-q", "-p", "anisph-cli"]
    subprocess.check_call(build, cwd=ROOT)
    anisph = os.path.join(ROOT, "target", "release", "anisph")
    if a.hypre:
        hypre_target = os.path.join(ROOT, "target", "hypre")
        subprocess.check_call(build + ["--features", "hypre"], cwd=ROOT,
                              env=dict(os.environ, CARGO_TARGET_DIR=hypre_target))
        anisph_hypre = os.path.join(hypre_target, "release", "anisph")
    sizes = {2: size, 3: (1e5 if a.quick else (a.size_3d or size))}
    pages = {"start": fresh_pages()}
    if pages["start"]:
        print(f"fresh pages: {pages['start']['seconds_per_gib']:.3f} s per GiB with 2 threads "
              f"({pages['start']['us_per_page']:.2f} us per 4 KiB page per thread)", flush=True)
    ours = {}
    for dim in (2, 3):
        bench_json = os.path.join(a.workdir, f"anisph_bench_{dim}d.json")
        print(f"anisph bench at N = {sizes[dim]:.0e}, dimension {dim}", flush=True)
        # before every timed program: write back what the builds and the exports left dirty
        # (measured: a 2D 1e6 full-scheme assembly right after 1.5 GB written without a sync
        # took 0.98 s, twice, against 0.89 and 0.79 s after one)
        os.sync()
        subprocess.check_call(bench_command(anisph, sizes[dim], dim, a.repeat, a.tolerance, bench_json)
                              + ["--export-matrix", a.workdir, "--export-format", "binary"]
                              # 3D is compared on the two-point matrix only; the full 3D scheme
                              # with AMG of the full matrix does not fit in 24 GiB at 1e6
                              + (["--full", "none"] if dim == 3 else []))
        bench = json.load(open(bench_json))
        ours[dim] = bench["rows"][0]
        # which candidate loop ran (ANISPH_SCAN caps it), so the neighbour ratios say what they measure
        ours[dim]["neighbour_search"] = bench["neighbour_search"]
        if a.hypre:
            hypre_json = os.path.join(a.workdir, f"anisph_bench_{dim}d_hypre.json")
            print(f"hypre rows (hypre-linked binary) at N = {sizes[dim]:.0e}, dimension {dim}", flush=True)
            os.sync()
            subprocess.check_call(bench_command(anisph_hypre, sizes[dim], dim, a.repeat, a.tolerance,
                                                hypre_json) + ["--no-locality"]
                                  + (["--full", "none"] if dim == 3 else []))
            hr = json.load(open(hypre_json))["rows"][0]
            for key in ("hypre_two_point", "hypre_full"):
                ours[dim][key] = hr.get(key)
    peers = {}
    os.sync()
    for dim in (2, 3):
        r = ours[dim]
        tag = f"{dim}d_{r['particles']}"
        meta = json.load(open(os.path.join(a.workdir, f"meta_{tag}.json")))
        wd = a.workdir
        pts = np.fromfile(os.path.join(wd, meta["points"]), dtype="<f8").reshape(-1, 5)
        x, vol, bnd = pts[:, :dim].copy(), pts[:, 3].copy(), pts[:, 4] != 0
        del pts
        radius = meta["support_radius"]
        print(f"\n{dim}D, {len(x)} particles: scipy cKDTree build + query_pairs (r = {radius:.4g})", flush=True)

        def search():
            return cKDTree(x).query_pairs(radius, output_type="ndarray")
        pairs, t_search = timed(a.repeat, search)
        print(f"    {t_search:.3f} s ({len(pairs)} pairs)", flush=True)
        entry = {"particles": len(x), "ckdtree_seconds": t_search, "pairs": int(len(pairs))}
        def assemble():
            return numpy_assembly(x, vol, bnd, meta["smoothing_length"], pairs, np, sp)
        mat, t_asm = timed(a.repeat, assemble)
        print(f"    numpy two-point assembly {t_asm:.3f} s ({mat.nnz} non-zeros)", flush=True)
        entry["numpy_assembly_seconds"] = t_asm
        entry["numpy_assembly_nnz"] = int(mat.nnz)
        del mat
        if dim == 2 and a.pairs > 0:
            entry["paired"] = paired_assembly(a, anisph, sizes[dim], assemble)
        del pairs

        def load(name):
            stem = os.path.join(wd, meta[name])
            indptr = np.fromfile(stem + ".indptr", dtype="<u8").astype(np.int64)
            indices = np.fromfile(stem + ".indices", dtype="<u4").astype(np.int32)
            data = np.fromfile(stem + ".data", dtype="<f8")
            n = len(indptr) - 1
            b = np.fromfile(os.path.join(wd, meta["rhs_" + name]), dtype="<f8")
            return sp.csr_matrix((data, indices, indptr), shape=(n, n)), b
        for name in (("two_point", "full") if dim == 2 else ("two_point",)):
            A, b = load(name)
            print(f"  pyamg on the exported {name} matrix ({A.shape[0]} unknowns, {A.nnz} non-zeros)",
                  flush=True)
            best, allr = pyamg_best(A, b, a.tolerance, a.repeat, pyamg, sla, np)
            entry[f"pyamg_{name}"] = {"best": best, "variants": allr}
            del A, b
        peers[dim] = entry
    triad, how = triad_gbps(np)
    pages["end"] = fresh_pages()
    r2, r3 = ours[2], ours[3]

    def ours_solve(r, name):
        runs = [r.get(f"solve_{name}")]
        if name == "full":  # the faster of AMG on the full matrix and on its spherical part
            runs.append(r.get("solve_full_spherical_amg"))
        return min(s["setup_seconds"] + s["solve_seconds"] for s in runs if s)

    def peer_solve(name, dim=2):
        e = peers[dim][f"pyamg_{name}"]
        return e["variants"][e["best"]]["seconds"] if e["best"] else float("nan")

    def hypre_time(r, name):
        s = r.get(f"hypre_{name}")
        return s["setup_seconds"] + s["solve_seconds"] if s else float("nan")
    ratios = {
        "neighbours_2d": peers[2]["ckdtree_seconds"] / r2["neighbours_seconds"],
        "neighbours_3d": peers[3]["ckdtree_seconds"] / r3["neighbours_seconds"],
        "assembly_2d": peers[2]["numpy_assembly_seconds"] / r2["assembly_two_point_seconds"],
        "assembly_3d": peers[3]["numpy_assembly_seconds"] / r3["assembly_two_point_seconds"],
        "assembly_2d_full": peers[2]["numpy_assembly_seconds"] / r2["assembly_full_seconds"],
        "solve_2d": peer_solve("two_point") / ours_solve(r2, "two_point"),
        "solve_2d_full": peer_solve("full") / ours_solve(r2, "full"),
        "solve_3d": peer_solve("two_point", 3) / ours_solve(r3, "two_point"),
        "assembly_2d_full_factored":
            peers[2]["numpy_assembly_seconds"] / r2["assembly_full_factored_seconds"],
        "solve_2d_full_factored": peer_solve("full") / ours_solve(r2, "full_factored"),
        "spmv_fraction_of_triad": r2["spmv_gb_per_s"] / triad,
    }
    paired = peers[2].get("paired")
    if paired:
        for state in (s for s in ("warm", "cold") if s in paired):
            ratios[f"assembly_2d_{state}"] = paired[state]["assembly_2d"]
            ratios[f"assembly_2d_full_{state}"] = paired[state]["assembly_2d_full"]
            ratios[f"assembly_2d_full_factored_{state}"] = paired[state]["assembly_2d_full_factored"]
    if a.hypre:
        ratios["solve_2d_hypre"] = hypre_time(r2, "two_point") / ours_solve(r2, "two_point")
        ratios["solve_2d_full_hypre"] = hypre_time(r2, "full") / ours_solve(r2, "full")
        ratios["solve_3d_hypre"] = hypre_time(r3, "two_point") / ours_solve(r3, "two_point")
    for dim in (2, 3):
        loc = ours[dim].get("locality")
        if loc:
            print(f"{dim}D randomly numbered: two-point SpMV {loc['shuffled']['spmv_gb_per_s']:.1f} GB/s, "
                  f"neighbours {loc['shuffled']['neighbours_seconds']:.3f} s; after Morton reordering "
                  f"({loc['morton_order_seconds']:.3f} s): {loc['morton']['spmv_gb_per_s']:.1f} GB/s, "
                  f"{loc['morton']['neighbours_seconds']:.3f} s")
        m = ours[dim].get("assembly_two_point_memory_ratio")
        if m:
            print(f"{dim}D two-point assembly: resident memory growth {m:.2f}x the matrix")
    print(f"\nanisph neighbour search: {ours[2]['neighbour_search']} (2D), {ours[3]['neighbour_search']} (3D)")
    print(f"STREAM triad {triad:.1f} GB/s ({how}); anisph SpMV {r2['spmv_gb_per_s']:.1f} GB/s (2D full)")
    if pages["start"] and pages["end"]:
        print("fresh pages (s per GiB, 2 threads): "
              f"{pages['start']['seconds_per_gib']:.3f} at the start, {pages['end']['seconds_per_gib']:.3f} at the end "
              f"({pages['start']['us_per_page']:.2f} and {pages['end']['us_per_page']:.2f} us per 4 KiB page per thread)")
    fa, fs = r2["assembly_full_seconds"], ours_solve(r2, "full")
    ga, gs = r2["assembly_full_factored_seconds"], ours_solve(r2, "full_factored")
    print(f"2D full scheme, assembly + GMRES+AMG: multiplied out {fa:.3f} + {fs:.3f} = {fa + fs:.3f} s, "
          f"factored {ga:.3f} + {gs:.3f} = {ga + gs:.3f} s")
    print("ratios (peer time / anisph time; spmv: fraction of triad):")
    for k, v in ratios.items():
        print(f"  {k:<24} {v:8.2f}")
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"ratios": ratios, "size": size, "sizes": sizes, "triad_gb_per_s": triad, "triad_method": how,
                       "fresh_pages": pages,
                       "anisph": ours, "peers": peers}, f, indent=1)
        print(f"wrote {a.json}")


if __name__ == "__main__":
    main()
