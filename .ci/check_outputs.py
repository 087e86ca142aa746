"""Checks the outputs of .ci/e2e with independent readers (meshio, scipy, pillow).

Prints one line per check and a closing 'N passed, M failed' line; exits non-zero on failure.
"""
import csv
import sys
from pathlib import Path

import meshio
import numpy as np
import scipy.io
from PIL import Image

out = Path(sys.argv[1])
solve = out / "solve"
results = []


def check(name, ok, detail=""):
    results.append(ok)
    print(f"{'ok  ' if ok else 'FAIL'} {name} {detail}")


# the VTU, read by a real VTK reader, against the CSV
mesh = meshio.read(solve / "rotated_aniso_2d.vtu")
with open(solve / "rotated_aniso_2d.csv") as f:
    rows = list(csv.DictReader(f))
check("vtu point count equals csv rows", len(mesh.points) == len(rows) == 41 * 41, f"({len(mesh.points)} points)")
fields = ["p", "u", "M_eigenvalues", "M_direction", "volume", "kind", "neighbours",
          "flag_positive_offdiagonal", "flag_infeasible_stencil", "flag_dmp_violation"]
missing = [f for f in fields if f not in mesh.point_data]
check("vtu has the documented point data", not missing, f"missing {missing}" if missing else "")
p_csv = np.array([float(r["p"]) for r in rows])
check("vtu p equals csv p", np.allclose(mesh.point_data["p"].ravel(), p_csv, rtol=1e-12, atol=1e-300))
ux = np.array([float(r["u_x"]) for r in rows])
check("vtu u is a 3-vector equal to csv u", mesh.point_data["u"].shape == (len(rows), 3) and np.allclose(mesh.point_data["u"][:, 0], ux))
check("M eigenvalues are 1e-3 and 1", np.allclose(mesh.point_data["M_eigenvalues"][0], [1e-3, 1.0]))

# a shaped domain: normals and part names, read by meshio
shaped = meshio.read(out / "shaped" / "annulus_2d.vtu")
check("shaped vtu names its boundary parts in field data",
      {k: int(v[0]) for k, v in shaped.field_data.items()} == {"boundary:outer": 0, "boundary:hole": 1})
part = shaped.point_data["boundary"].ravel()
normal = shaped.point_data["normal"]
r = np.hypot(shaped.points[:, 0], shaped.points[:, 1])
radial = shaped.points[:, :2] / np.maximum(r, 1e-300)[:, None]
sign = np.where(part == 0, 1.0, -1.0)[:, None]
on = part >= 0
check("shaped vtu normals are the circles' (outward, reversed on the hole)",
      on.sum() > 50 and np.allclose(normal[on, :2], sign[on] * radial[on], atol=1e-8))

# the MatrixMarket system, read by scipy
A = scipy.io.mmread(solve / "rotated_aniso_2d_A.mtx").tocsr()
b = scipy.io.mmread(solve / "rotated_aniso_2d_b.mtx").ravel()
x = scipy.io.mmread(solve / "rotated_aniso_2d_x.mtx").ravel()
res = np.linalg.norm(A @ x - b) / np.linalg.norm(b)
check("scipy loads A, b, p_h and A @ p_h = b", A.shape == (39 * 39, 39 * 39) and res < 1e-10, f"(relative residual {res:.2e})")
interior = [i for i, r in enumerate(rows) if r["kind"] == "0"]
check("p_h of the matrix equals p of the csv at the unknowns", np.allclose(x, p_csv[interior], rtol=1e-12))

# the field plot
img = np.asarray(Image.open(solve / "rotated_aniso_2d_p.png").convert("RGB"))
check("field plot is not blank", (img.min(axis=2) < 200).mean() > 0.05)

# the HTML report in headless Chromium
dom = (out / "dom.html").read_text()
check("report renders in Chromium with its three images loaded", 'data-images-loaded="3"' in dom)
check("report has the deck's values", "1.991" in dom and "highly distorted" in dom)
shot = np.asarray(Image.open(out / "report.png").convert("RGB"))
dark = (shot.min(axis=2) < 128).mean()
check("report screenshot is not blank", dark > 0.01, f"({100 * dark:.1f}% dark pixels)")
for name in ["cloud.png", "convergence_p.png", "convergence_u.png", "convergence_p.svg", "convergence_u.svg", "study.json"]:
    check(f"report has {name}", (out / "report" / name).stat().st_size > 1000)

failed = results.count(False)
print(f"e2e: {results.count(True)} passed, {failed} failed")
sys.exit(1 if failed else 0)
