"""Checks the outputs of .ci/e2e with independent readers (meshio, VTK, scipy, pillow).

Prints one line per check and a closing 'N passed, M failed' line; exits non-zero on failure.
"""
import csv
import os
import subprocess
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

# every .vtu encoding, read by meshio and by VTK's own reader: the points and every field
# equal the CSV's to the last bit
from vtkmodules.util.numpy_support import vtk_to_numpy
from vtkmodules.vtkIOXML import vtkXMLUnstructuredGridReader


def csv_columns(path):
    with open(path) as f:
        reader = csv.reader(f)
        header = next(reader)
        table = np.array([[float(v) for v in row] for row in reader])
    return {name: table[:, k] for k, name in enumerate(header)}


def as_columns(points, point_data):
    cols = {"x": points[:, 0], "y": points[:, 1]}
    for name, v in point_data.items():
        v = np.asarray(v, dtype=np.float64)
        if v.ndim == 1 or v.shape[1] == 1:
            cols[name] = v.ravel()
        elif v.shape[1] == 3:
            cols.update({f"{name}_{a}": v[:, k] for k, a in enumerate("xyz")})
        else:
            cols.update({f"{name}_{k}": v[:, k] for k in range(v.shape[1])})
    return cols


def vtk_read(path):
    r = vtkXMLUnstructuredGridReader()
    r.SetFileName(str(path))
    r.Update()
    g = r.GetOutput()
    pd = g.GetPointData()
    data = {pd.GetArrayName(k): vtk_to_numpy(pd.GetArray(k)) for k in range(pd.GetNumberOfArrays())}
    return vtk_to_numpy(g.GetPoints().GetData()), data, r.GetErrorCode()


variants = [("binary-true", solve / "rotated_aniso_2d.vtu", solve / "rotated_aniso_2d.csv")]
variants += [(d.name, d / "case.vtu", d / "case.csv") for d in sorted((out / "enc").iterdir())]
for name, vtu, table in variants:
    want = csv_columns(table)
    if name.endswith("float32"):
        # every column as the nearest float32 (the integer ones are exact in float32 too)
        want = {k: v.astype(np.float32).astype(np.float64) for k, v in want.items()}
    m = meshio.read(vtu)
    got_meshio = as_columns(m.points, m.point_data)
    pts, data, code = vtk_read(vtu)
    got_vtk = as_columns(pts, data)
    for reader, got in [("meshio", got_meshio), ("VTK", got_vtk)]:
        bad = [k for k in want if k not in got or not np.array_equal(got[k], want[k])]
        check(f"{name} vtu read by {reader}: points and {len(want) - 2} field columns equal the csv bit for bit (float32: the nearest float32)",
              not bad and len(want) >= 15 and len(got) == len(want), f"(differ: {bad[:5]})" if bad else "")
    check(f"{name} vtu: VTK's reader reports no error", code == 0)
sizes = {name: vtu.stat().st_size for name, vtu, _ in variants}
check("binary compressed < binary < base64 < ascii in size",
      sizes["binary-true"] < sizes["binary-false"] < sizes["base64-false"] < sizes["ascii-false"], f"{sizes}")
check("Float32 binary compressed at most 0.65 of the Float64 one",
      sizes["binary-true-float32"] <= 0.65 * sizes["binary-true"], f"{sizes}")

# point files written by meshio (ASCII, binary, zlib-compressed) read back and solve to the
# same answer (with a smooth source: the case's step source switches whole rows of particles on
# or off at |x - 1/2| = 0.1, where meshio's 12-digit ASCII moves a point by an ulp)
bin_ = os.environ["ANISPH_BIN"]
cols = csv_columns(solve / "rotated_aniso_2d.csv")
cloud = np.column_stack([cols["x"], cols["y"], np.zeros_like(cols["x"])])
answers = {}
for label, kw in [("ascii", dict(binary=False)), ("binary", dict(binary=True, compression=None)),
                  ("zlib", dict(binary=True, compression="zlib"))]:
    d = out / "meshio" / label
    d.mkdir(parents=True)
    meshio.write(d / "points.vtu", meshio.Mesh(cloud, [("vertex", np.arange(len(cloud))[:, None])],
                 point_data={"kind": cols["kind"].astype(np.int32), "volume": cols["volume"]}), **kw)
    case = out / "enc" / "ascii-false" / "case.toml"
    text = case.read_text().split("[output]")[0].replace('distribution = "uniform"', 'file = "points.vtu"')
    text = text.replace("n = 40\n", "").replace(
        'source = "step(0.1 - abs(x - 0.5))*step(0.1 - abs(y - 0.5))"', 'source = "1 + x*y"')
    (d / "case.toml").write_text(text + '[output]\ncsv = true\nvtu = false\n')
    run = subprocess.run([bin_, "solve", str(d / "case.toml"), "-q", "--no-monotone", "--out", str(d)],
                         capture_output=True, text=True)
    check(f"meshio {label} point file solves", run.returncode == 0, run.stderr[-300:])
    if run.returncode == 0:
        answers[label] = csv_columns(d / "case.csv")["p"]
ok = len(answers) == 3
check("meshio's binary and zlib point files give the same p, bit for bit",
      ok and np.array_equal(answers["binary"], answers["zlib"]))
gap = np.abs(answers["ascii"] - answers["binary"]).max() / np.abs(answers["binary"]).max() if ok else np.inf
check("meshio's ASCII point file gives that p to its 12 digits", gap < 1e-9, f"(relative gap {gap:.1e})")

# grids: anisph's .npy read by numpy (axis 0 is x), its .vti by VTK (cells x fastest); numpy's
# own files (Fortran order, float32, a scalar layout) solve as anisph's C-order float64 ones
grid = out / "grid"
k = np.load(grid / "formula.npy")
xc, yc = np.meshgrid((np.arange(5) + 0.5) * 2 / 5, (np.arange(3) + 0.5) / 3, indexing="ij")
expected = np.stack([1 + xc + 10 * yc, 2 + yc * yc, 0.1 * xc], axis=-1)
check("numpy reads anisph's grid .npy: shape (nx, ny, 3), cell [i, j] at index [i, j]",
      k.shape == (5, 3, 3) and np.allclose(k, expected, rtol=1e-14, atol=0))
from vtkmodules.vtkIOXML import vtkXMLImageDataReader
reader = vtkXMLImageDataReader()
reader.SetFileName(str(grid / "formula.vti"))
reader.Update()
image = reader.GetOutput()
cells = vtk_to_numpy(image.GetCellData().GetArray("tensor")) if image.GetCellData().GetArray("tensor") else None
check("VTK reads anisph's .vti: 15 cells x fastest, bounds [0, 2] x [0, 1]",
      cells is not None and np.array_equal(cells, k.transpose(1, 0, 2).reshape(-1, 3))
      and np.allclose(image.GetBounds()[:4], [0, 2, 0, 1]))
layers = np.array([[1.0, 4.0, 16.0], [2.0, 8.0, 32.0]])  # 2 x 3 cells, exact in float32
np.save(grid / "c64.npy", layers)
np.save(grid / "f32.npy", np.asfortranarray(layers.astype(np.float32)))
pressures = {}
for name in ["c64", "f32"]:
    (grid / f"{name}.toml").write_text(f"""dimension = 2
[domain]
min = [0.0, 0.0]
max = [1.0, 1.0]
[particles]
n = 25
[problem]
source = "1"
tensor = {{ grid = "{name}.npy" }}
""")
    run = subprocess.run([os.environ["ANISPH_BIN"], "solve", str(grid / f"{name}.toml"), "-q", "--no-monotone", "--out", str(grid / "out")], capture_output=True, text=True)
    ok = run.returncode == 0
    pressures[name] = np.array(csv_columns(grid / "out" / f"{name}.csv")["p"]) if ok else None
check("numpy's Fortran-order float32 .npy solves exactly as its C-order float64 one",
      all(v is not None for v in pressures.values()) and np.array_equal(pressures["c64"], pressures["f32"]))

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
arrows = np.asarray(Image.open(solve / "rotated_aniso_2d_u.png").convert("RGB"))
black = (arrows.max(axis=2) < 40).mean()
check("the velocity plot draws black arrows over the colours", black > 0.005 and (img.max(axis=2) < 40).mean() < black, f"({100 * black:.1f}% black pixels)")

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
