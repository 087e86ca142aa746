"""The deck's convergence table from Python, with a convergence plot.

    python examples/python/deck_table.py [--levels 20,40,80,160] [--plot deck.png]

Rows: tensors D = diag(1, 1/4) and N (D rotated by 30 degrees), on uniform, weakly (jitter
0.1) and highly (jitter 0.3) distorted lattices, scheme lukyanov-vuik (the deck's); the same
numbers as `anisph study deck`. The plot needs matplotlib.
"""

import argparse

import numpy as np

import anisph

EXACT = "sin(pi*x)*cosh(y) + x*y^2"
TENSORS = {"D": [["1", "0"], ["0", "1/4"]], "N": [["13/16", "3*sqrt(3)/16"], ["3*sqrt(3)/16", "7/16"]]}
DISTRIBUTIONS = {"uniform": None, "weakly distorted": 0.1, "highly distorted": 0.3}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--levels", default="20,40,80,160")
    parser.add_argument("--scheme", default="lukyanov-vuik")
    parser.add_argument("--plot", default=None, help="write the convergence plot (PNG)")
    args = parser.parse_args()
    levels = [int(v) for v in args.levels.split(",")]
    table = []
    for tensor, m in TENSORS.items():
        for name, jitter in DISTRIBUTIONS.items():
            s = anisph.study(anisph.Problem(tensor=m, exact=EXACT), levels=levels,
                             cloud=anisph.lattice(2, jitter=jitter), scheme=args.scheme)
            row = s.report["rows"][0]
            h = [lv["h"] for lv in row["levels"]]
            ep = [lv["err_p"] for lv in row["levels"]]
            table.append((tensor, name, row["alpha_p"], row["alpha_u"], h, ep))
            print(f"{tensor}  {name:17s}  alpha_p = {row['alpha_p']:5.2f}  alpha_u = {row['alpha_u']:5.2f}"
                  f"  e_p finest = {ep[-1]:.2e}")
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6, 4.5))
        for tensor, name, alpha, _, h, ep in table:
            ax.loglog(h, ep, "o-" if tensor == "N" else "s--", label=f"{tensor}, {name} ({alpha:.2f})")
        h = np.array(table[0][4])
        ax.loglog(h, table[0][5][0] * (h / h[0]) ** 2, "k:", label="h^2")
        ax.set_xlabel("h")
        ax.set_ylabel("relative L2 error of p")
        ax.set_title(f"anisph {args.scheme}: the deck's rows")
        ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(args.plot, dpi=120)
        print(f"wrote {args.plot}")


if __name__ == "__main__":
    main()
