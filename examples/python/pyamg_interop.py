"""Assemble in anisph, solve with pyamg (and scipy), compare with anisph's own solve.

    python examples/python/pyamg_interop.py [--n 200] [--case cases/rotated_aniso_2d.toml]
"""

import argparse
import time

import numpy as np
import scipy.sparse.linalg

import anisph


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=200)
    parser.add_argument("--case", default="cases/rotated_aniso_2d.toml")
    args = parser.parse_args()
    import pyamg

    d = anisph.Case.from_toml(args.case).discretise(n=args.n)
    t = time.perf_counter()
    a, b = d.matrix()
    t_matrix = time.perf_counter() - t
    print(f"{a.shape[0]} unknowns, {a.nnz} non-zeros (assembled in {t_matrix:.2f} s)")

    t = time.perf_counter()
    ours = d.solve(rtol=1e-10)
    print(f"anisph: {ours.solver}, {ours.iterations} iterations, {time.perf_counter() - t:.2f} s end to end")

    t = time.perf_counter()
    ml = pyamg.smoothed_aggregation_solver(a, symmetry="nonsymmetric")
    residuals: list[float] = []
    x = ml.solve(b, tol=1e-10, accel="gmres", maxiter=500, residuals=residuals)
    print(f"pyamg SA + GMRES: {len(residuals) - 1} iterations, {time.perf_counter() - t:.2f} s (matrix given)")

    scale = np.abs(ours.p).max()
    print(f"max |pyamg - anisph| / max |p| = {np.abs(x - ours.p[d.rows]).max() / scale:.1e}")
    if a.shape[0] <= 200_000:
        x_lu = scipy.sparse.linalg.spsolve(a.tocsc(), b)
        print(f"max |scipy LU - anisph| / max |p| = {np.abs(x_lu - ours.p[d.rows]).max() / scale:.1e}")
    if np.isfinite(ours.errors["p"]):
        print(f"relative L2 error of p against the exact solution: {ours.errors['p']:.3e}")


if __name__ == "__main__":
    main()
