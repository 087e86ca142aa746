"""The cost of calling anisph from Python: the same solve from the CLI and from the module.

    python bench/python_overhead.py [--n 999] [--repeat 3] [--case cases/deck_2d.toml]

Times `anisph solve CASE --n N --no-output --no-monotone` (wall time of the process) and
`anisph.Case.from_toml(CASE).solve(n=N)` (wall time of the call, the module imported once),
alternating, and prints the medians and their ratio. The Python call also returns every
output field as numpy arrays; the CLI writes none. Needs the module installed
(`pip install ./crates/anisph-py`) and the release binary (`cargo build --release`).
"""

import argparse
import os
import statistics
import subprocess
import time

import anisph


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=999)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--case", default="cases/deck_2d.toml")
    parser.add_argument("--bin", default=os.environ.get("ANISPH_BIN", "target/release/anisph"))
    args = parser.parse_args()
    case = anisph.Case.from_toml(args.case)
    cli, py = [], []
    for _ in range(args.repeat):
        t = time.perf_counter()
        subprocess.run([args.bin, "solve", args.case, "--n", str(args.n), "--no-output", "--no-monotone", "-q"],
                       check=True, stdout=subprocess.DEVNULL)
        cli.append(time.perf_counter() - t)
        t = time.perf_counter()
        r = case.solve(n=args.n)
        py.append(time.perf_counter() - t)
    c, p = statistics.median(cli), statistics.median(py)
    print(f"{args.case} n = {args.n}: {len(r.p)} particles, {r.iterations} iterations")
    print(f"CLI    median {c:.2f} s  ({', '.join(f'{v:.2f}' for v in cli)})")
    print(f"Python median {p:.2f} s  ({', '.join(f'{v:.2f}' for v in py)})")
    print(f"Python / CLI = {p / c:.3f}")


if __name__ == "__main__":
    main()
