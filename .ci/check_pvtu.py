"""Reads anisph-mpi's .pvtu with VTK's parallel reader and checks it against summary.json:
every particle once, the pressure finite, every rank's piece present, and the pressure error
recomputed from the file's fields equal to the summary's.

Usage: check_pvtu.py OUT_DIR (the --out of `anisph-mpi solve`).
"""
import json
import sys
from pathlib import Path

import numpy as np
from vtkmodules.util.numpy_support import vtk_to_numpy
from vtkmodules.vtkIOXML import vtkXMLPUnstructuredGridReader

out = Path(sys.argv[1])
summary = json.loads((out / "summary.json").read_text())
reader = vtkXMLPUnstructuredGridReader()
reader.SetFileName(str(out / "solution.pvtu"))
reader.Update()
grid = reader.GetOutput()
data = grid.GetPointData()
p = vtk_to_numpy(data.GetArray("pressure"))
pe = vtk_to_numpy(data.GetArray("exact_pressure"))
ranks = vtk_to_numpy(data.GetArray("rank"))
kind = vtk_to_numpy(data.GetArray("kind"))
failures = []


def check(name, ok, detail=""):
    print(f"{'ok  ' if ok else 'FAIL'} {name} {detail}")
    if not ok:
        failures.append(name)


check("every particle once", grid.GetNumberOfPoints() == summary["particles"], f"({grid.GetNumberOfPoints()} points)")
check("pressure finite", bool(np.all(np.isfinite(p))))
check("one piece per rank", sorted(set(ranks.tolist())) == list(range(summary["ranks"])))
unknown = kind != 1
e_max = np.max(np.abs(p - pe)[unknown]) / np.max(np.abs(pe)[unknown])
check("max pressure error from the file equals the summary's", abs(e_max - summary["errors"][1]) <= 1e-12 * max(1.0, e_max), f"({e_max:.6e} vs {summary['errors'][1]:.6e})")
print(f"{len(failures)} failed")
sys.exit(1 if failures else 0)
