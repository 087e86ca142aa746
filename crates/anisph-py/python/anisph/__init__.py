"""anisph: the generalised Laplace equation -div(M(r) grad p) = g on particle clouds.

Meshless SPH and meshless-finite-difference schemes for anisotropic (M a full symmetric
tensor) and heterogeneous (M varying in space) media, in 1D, 2D and 3D. This module is the
command-line tool's pipeline called from Python: the same cases, the same numbers, numpy
arrays in and out, matrices as ``scipy.sparse.csr_array``.

>>> import anisph
>>> cloud = anisph.lattice(20, jitter=0.1)
>>> problem = anisph.Problem(tensor=[[1, 0], [0, 0.25]], exact="sin(pi*x)*cosh(y)")
>>> result = anisph.discretise(cloud, problem, scheme="lv-tensor").solve()
>>> result.errors["p"] < 1e-2
True

Everything is in the caller's particle order; the numbering anisph uses inside (a Morton
order for clouds given as arrays) never shows. See docs/python.md for the tutorial.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence, Union

import numpy as np

from . import _anisph
from ._anisph import InputError, SolverError, __version__, set_threads, threads

__all__ = [
    "Case",
    "Cloud",
    "Discretisation",
    "InputError",
    "Problem",
    "Result",
    "SolverError",
    "Study",
    "__version__",
    "discretise",
    "kernels",
    "lattice",
    "monotone",
    "schemes",
    "set_threads",
    "study",
    "threads",
]

KINDS = ("interior", "dirichlet", "flux")
"""The particle kinds, by their codes 0, 1, 2 (``Cloud.kinds``)."""


def schemes() -> list[dict[str, Any]]:
    """The schemes: ``[{"name", "summary", "default"}, ...]`` (``anisph schemes``)."""
    return [{"name": n, "summary": s, "default": d} for n, s, d in _anisph.schemes()]


def kernels() -> list[str]:
    """The kernels' names, the default first."""
    return _anisph.kernels()


# --------------------------------------------------------------------------------------------
# cases are written as the TOML the command-line tool reads: one parser checks both


def _toml_value(v: Any, where: str) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        v = float(v)
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, Mapping):
        items = ", ".join(f"{json.dumps(str(k))} = {_toml_value(x, f'{where}.{k}')}" for k, x in v.items())
        return "{ " + items + " }"
    if isinstance(v, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_toml_value(x, where) for x in v) + "]"
    raise InputError(f"{where}: {type(v).__name__} is not a number, string, list or table")


def _toml(tables: Mapping[str, Any]) -> str:
    lines = []
    for key, value in tables.items():
        if not isinstance(value, Mapping):
            lines.append(f"{key} = {_toml_value(value, key)}")
    for key, value in tables.items():
        if isinstance(value, Mapping):
            lines.append(f"[{key}]")
            lines.extend(f"{json.dumps(str(k))} = {_toml_value(v, f'{key}.{k}')}" for k, v in value.items())
    return "\n".join(lines) + "\n"


def _merge(tables: Mapping[str, Any], changes: Mapping[str, Any]) -> dict[str, Any]:
    out = {k: (dict(v) if isinstance(v, Mapping) else v) for k, v in tables.items()}
    for key, value in changes.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = {**out[key], **value}
        else:
            out[key] = value
    return out


# the keyword arguments every run takes, and where they go in a case
_RUN_KEYS = {
    "n": ("particles", "n"),
    "levels": ("particles", "levels"),
    "kappa": ("particles", "kappa"),
    "scheme": ("scheme", "name"),
    "kernel": ("scheme", "kernel"),
    "gradient": ("scheme", "gradient"),
    "limiter": ("scheme", "limiter"),
    "solver": ("solver", "name"),
    "preconditioner": ("solver", "preconditioner"),
    "rtol": ("solver", "tolerance"),
    "max_iterations": ("solver", "max_iterations"),
    "restart": ("solver", "restart"),
    "deviatoric": ("solver", "deviatoric"),
    "amg_matrix": ("solver", "amg_matrix"),
    "incomplete_support": ("particles", "incomplete_support"),
}


def _run_changes(options: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    changes: dict[str, dict[str, Any]] = {}
    for key, value in options.items():
        if key not in _RUN_KEYS:
            known = ", ".join(sorted(_RUN_KEYS))
            raise InputError(f"unknown option `{key}` (known: {known})")
        if value is None:
            continue
        table, entry = _RUN_KEYS[key]
        if key in ("n", "max_iterations", "restart"):
            value = _positive_int(value, key)
        if key == "levels":
            value = [_positive_int(v, "levels") for v in value]
        changes.setdefault(table, {})[entry] = value
    return changes


def _positive_int(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise InputError(f"`{name}` = {value!r}: expected a positive integer")
    return int(value)


# --------------------------------------------------------------------------------------------
# arrays


def _float_array(value: Any, name: str, shape: tuple[int | None, ...]) -> np.ndarray:
    """`value` as a C-contiguous float64 array of `shape` (None: any length), finite."""
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise InputError(f"`{name}`: not an array of numbers ({e})") from None
    if a.ndim != len(shape) or any(s is not None and s != t for s, t in zip(shape, a.shape)):
        names = [str(s) if s is not None else "N" if k == 0 else "D" for k, s in enumerate(shape)]
        want = "(" + ", ".join(names) + ("," if len(shape) == 1 else "") + ")"
        raise InputError(f"`{name}` has shape {a.shape}, expected {want}")
    bad = np.flatnonzero(~np.isfinite(a.reshape(a.shape[0], -1)).all(axis=1)) if a.size else []
    if len(bad):
        raise InputError(f"`{name}`: row {bad[0]} is not finite ({a[bad[0]]})")
    return np.ascontiguousarray(a)


def _fields(raw: dict, dim: int) -> dict[str, np.ndarray]:
    """The Rust layer's flat fields as (N,) or (N, components) arrays; points and vectors
    (N, dim)."""
    components = raw["components"]
    out = {"points": raw["points"].reshape(-1, 3)[:, :dim].copy()}
    for name, c in components.items():
        # vectors come padded to 3 components (as VTK wants them)
        out[name] = raw[name] if c == 1 else raw[name].reshape(-1, c)[:, :dim].copy() if c == 3 else raw[name].reshape(-1, c)
    return out


# --------------------------------------------------------------------------------------------
# clouds


class Cloud:
    """Particles: a generated lattice (:func:`lattice`) or given positions
    (:meth:`Cloud.from_arrays`).

    Attributes are numpy arrays in the caller's order: ``points`` (N, D), ``volumes`` (N,),
    ``kinds`` (N,) codes into :data:`KINDS` (for a lattice: with Dirichlet faces; the problem's
    boundary conditions decide them when it is discretised), ``normals`` (N, D) and
    ``boundary`` (N,) part indices into ``part_names`` (-1 off the boundary; on a box only
    for given clouds that name their parts).
    """

    def __init__(self, tables: dict[str, Any], points: dict[str, Any] | None, dim: int):
        self._tables = tables
        self._points = points
        self.dim = dim
        self._fields: dict[str, np.ndarray] | None = None
        self._part_names: list[str] = []

    @classmethod
    def from_arrays(
        cls,
        points: Any,
        volumes: Any = None,
        kinds: Any = None,
        normals: Any = None,
        boundary: Any = None,
        areas: Any = None,
        part_names: Sequence[str] | None = None,
    ) -> "Cloud":
        """A cloud of given particles, checked as a point file is (docs/case-format.md).

        points: (N, D) positions, D = 1, 2 or 3. volumes: (N,) (default: the bounding box's
        share). kinds: (N,) of "interior" | "dirichlet" | "flux" or 0 | 1 | 2 (default: the
        boundary conditions decide). boundary: (N,) the part each particle lies on, as names
        ("" off the boundary) or indices into ``part_names`` (-1 off the boundary); the parts
        then replace the bounding box's faces and a problem's ``boundary`` names them.
        normals: (N, D) outward normals of the boundary particles (needed for Neumann and Robin
        parts). areas: (N,) the boundary length/area each boundary particle stands for.

        >>> import numpy as np, anisph
        >>> xy = np.random.default_rng(1).random((400, 2))
        >>> anisph.Cloud.from_arrays(xy).dim
        2
        """
        p = _float_array(points, "points", (None, None))
        n, dim = p.shape
        if dim not in (1, 2, 3):
            raise InputError(f"`points` has {dim} columns: expected 1, 2 or 3 coordinates")
        given: dict[str, Any] = {"dimension": dim, "points": p.ravel()}
        if volumes is not None:
            given["volumes"] = _float_array(volumes, "volumes", (n,))
        if kinds is not None:
            given["kinds"] = _kinds(kinds, n)
        if boundary is not None:
            given["boundary"] = _parts(boundary, n, part_names)
        if normals is not None:
            given["normals"] = _float_array(normals, "normals", (n, dim)).ravel()
        if areas is not None:
            given["areas"] = _float_array(areas, "areas", (n,))
        tables = {
            "domain": {"min": p.min(axis=0).tolist(), "max": p.max(axis=0).tolist()},
            "particles": {"file": "<arrays>"},
        }
        return cls(tables, given, dim)

    def _load(self) -> dict[str, np.ndarray]:
        if self._fields is None:
            plan = _plan(self, None, "anisph.Cloud", self._tables, {})
            raw = plan.cloud()
            self._part_names = list(raw["part_names"])
            self._fields = _fields(raw, self.dim)
        return self._fields

    @property
    def points(self) -> np.ndarray:
        return self._load()["points"]

    @property
    def volumes(self) -> np.ndarray:
        return self._load()["volume"]

    @property
    def kinds(self) -> np.ndarray:
        return self._load()["kind"]

    @property
    def normals(self) -> np.ndarray | None:
        return self._load().get("normal")

    @property
    def boundary(self) -> np.ndarray | None:
        return self._load().get("boundary")

    @property
    def part_names(self) -> list[str]:
        self._load()
        return self._part_names

    def __len__(self) -> int:
        return len(self.points)

    def __repr__(self) -> str:
        what = "given" if self._points is not None else "lattice"
        return f"<anisph.Cloud {what}, {self.dim}D>"


def _kinds(kinds: Any, n: int) -> list[str]:
    a = np.asarray(kinds)
    if a.shape != (n,):
        raise InputError(f"`kinds` has shape {a.shape}, expected ({n},)")
    return [str(k) for k in a.tolist()]


def _parts(boundary: Any, n: int, part_names: Sequence[str] | None) -> list[str]:
    a = np.asarray(boundary)
    if a.shape != (n,):
        raise InputError(f"`boundary` has shape {a.shape}, expected ({n},)")
    if a.dtype.kind in "iu":
        names = list(part_names) if part_names is not None else None
        out = []
        for i, b in enumerate(a.tolist()):
            if b < 0:
                out.append("")
            elif names is None:
                out.append(str(b))
            elif b < len(names):
                out.append(names[b])
            else:
                raise InputError(f"`boundary`: row {i} is part {b}, but part_names has {len(names)}")
        return out
    return ["" if b is None else str(b) for b in a.tolist()]


def lattice(
    n: int,
    *,
    dim: int | None = None,
    domain: Sequence[Sequence[float]] | None = None,
    jitter: float | None = None,
    smooth: float | None = None,
    seed: int = 7,
) -> Cloud:
    """A lattice with ``n`` cells on the longest side of ``domain`` = (min, max) (default: the
    unit square, or cube for ``dim=3``), optionally jittered (each interior coordinate moves by
    up to ``jitter`` times the spacing, seeded) or smoothly mapped (amplitude ``smooth``).

    >>> anisph.lattice(20).points.shape
    (441, 2)
    """
    n = _positive_int(n, "n")
    if domain is None:
        d = 2 if dim is None else dim
        domain = ([0.0] * d, [1.0] * d)
    lo, hi = (list(map(float, domain[0])), list(map(float, domain[1])))
    if dim is not None and len(lo) != dim:
        raise InputError(f"`domain` has {len(lo)} coordinates but dim = {dim}")
    if len(lo) != len(hi) or len(lo) not in (1, 2, 3):
        raise InputError("`domain` must be (min, max), each with 1, 2 or 3 coordinates")
    particles: dict[str, Any] = {"n": n, "seed": seed}
    if jitter is not None and smooth is not None:
        raise InputError("give `jitter` or `smooth`, not both")
    if jitter is not None:
        particles.update(distribution="jitter", amplitude=jitter)
    elif smooth is not None:
        particles.update(distribution="smooth", amplitude=smooth)
    else:
        particles["distribution"] = "uniform"
        del particles["seed"]
    tables = {"domain": {"min": lo, "max": hi}, "particles": particles}
    return Cloud(tables, None, len(lo))


# --------------------------------------------------------------------------------------------
# problems

Field = Union[float, str, Callable[[np.ndarray], Any], np.ndarray]


@dataclass
class Problem:
    """-div(M grad p) = g with boundary conditions.

    tensor: M as a number or formula (M = m I), a D x D list of numbers or formulas in x, y,
    z, a table ``{"eigenvalues": [...], "angle": degrees}``, a callable of the (N, D) points
    returning (N, D, D) tensors or (N,) scalars (called once, vectorised), or such an array.
    A tensor read from cell data is the case file's table, e.g. ``{"grid": "perm.npy"}``,
    ``{"grid": path, "sample": "linear"}`` or ``{"grid": path, "orientation": path}`` (relative
    paths are taken from the working directory). exact: the exact solution as a formula (the source, the Dirichlet data and the
    errors follow; needs the tensor as formulas). source, dirichlet: a number, a formula, a
    callable of the points or an (N,) array (defaults 0). boundary: the case file's
    ``[boundary]`` table, e.g. ``{"right": "neumann", "hole": {"robin": {"alpha": 1, "beta":
    1}}}``. wells: the case file's ``[[problem.well]]`` tables, e.g. ``[{"name": "injector",
    "at": [0, 0], "rate": 1.0, "radius": 0.05}]`` (``from``/``to`` for a line well in 3D);
    ``Result.wells`` reports their pressures.
    """

    tensor: Any
    exact: str | None = None
    source: Field | None = None
    dirichlet: Field | None = None
    boundary: Mapping[str, Any] = field(default_factory=dict)
    wells: Sequence[Mapping[str, Any]] = ()

    def _tables(self, dim: int, points: Callable[[], np.ndarray]) -> tuple[dict, dict]:
        """The `[problem]` and `[boundary]` tables and the per-particle values."""
        problem: dict[str, Any] = {}
        values: dict[str, np.ndarray] = {}
        tensor = self.tensor
        if callable(tensor):
            tensor = tensor(points())
        if isinstance(tensor, np.ndarray) and tensor.ndim in (1, 3):
            values["tensors"] = _tensor_values(tensor, dim, len(points()))
            problem["tensor"] = np.eye(dim).tolist()
        elif isinstance(tensor, (int, float, str)) and not isinstance(tensor, bool):
            problem["tensor"] = [[tensor if r == c else 0 for c in range(dim)] for r in range(dim)]
        elif isinstance(tensor, np.ndarray):
            problem["tensor"] = _float_array(tensor, "tensor", (dim, dim)).tolist()
        elif isinstance(tensor, Mapping) and "grid" in tensor:
            files = {}
            for key in ("grid", "orientation"):
                if key not in tensor:
                    continue
                if not isinstance(tensor[key], (str, os.PathLike)):
                    raise InputError(f"`tensor`: {key} must be a path, not {type(tensor[key]).__name__}")
                files[key] = os.path.abspath(os.fspath(tensor[key]))
            problem["tensor"] = {**tensor, **files}
        else:
            problem["tensor"] = tensor
        if self.exact is not None:
            problem["exact"] = str(self.exact)
        for name in ("source", "dirichlet"):
            v = getattr(self, name)
            if v is None:
                continue
            if callable(v):
                v = v(points())
            if isinstance(v, (int, float, str)) and not isinstance(v, bool):
                problem[name] = str(v)
            else:
                values[name] = _float_array(v, name, (len(points()),))
                problem[name] = "0"  # the values replace it
        if self.exact is None and "source" not in problem:
            problem["source"] = "0"
        if isinstance(self.wells, Mapping) or not all(isinstance(w, Mapping) for w in self.wells):
            raise InputError("`wells`: expected a list of tables, e.g. [{\"at\": [0, 0], \"rate\": 1, \"radius\": 0.05}]")
        if self.wells:
            problem["well"] = [dict(w) for w in self.wells]
        return {"problem": problem, "boundary": dict(self.boundary)}, values


def _tensor_values(t: np.ndarray, dim: int, n: int) -> np.ndarray:
    if t.ndim == 1:
        s = _float_array(t, "tensor", (n,))
        return (s[:, None, None] * np.eye(dim)).ravel()
    return _float_array(t, "tensor", (n, dim, dim)).ravel()


# --------------------------------------------------------------------------------------------
# the pipeline


def _plan(cloud: Cloud | None, values: dict | None, name: str, tables: dict, changes: dict, text: str | None = None):
    """The compiled plan of `tables` changed by `changes`, with the cloud's arrays; `text`
    is the case file's own text, used as it is where nothing changes (so that messages give
    its lines)."""
    if text is not None and not changes:
        return _anisph.Plan(text, name, None, values or None)
    tables = _merge(tables, changes)
    if "problem" not in tables:
        dim = tables["dimension"] if "dimension" in tables else cloud.dim  # type: ignore[union-attr]
        tables = _merge(tables, {"problem": {"tensor": np.eye(dim).tolist(), "source": "0"}})
    if "dimension" not in tables and cloud is not None:
        tables = {"dimension": cloud.dim, **tables}
    points = cloud._points if cloud is not None else None
    return _anisph.Plan(_toml(tables), name, points, values or None)


class Discretisation:
    """A problem on a cloud with a scheme: its matrices and its solve.

    Each call runs the pipeline (cloud, neighbours, operators, assembly) afresh; nothing is
    cached between calls but the row map.
    """

    def __init__(self, cloud: Cloud | None, tables: dict, values: dict, name: str, dim: int, text: str | None = None):
        self._text = text
        self._cloud = cloud
        self._tables = tables
        self._values = values
        self._name = name
        self.dim = dim
        self.rows: np.ndarray | None = None
        """After :meth:`matrix`: the particle (caller's numbering) of each unknown."""

    def _plan(self, **options: Any):
        return _plan(self._cloud, self._values, self._name, self._tables, _run_changes(options), self._text)

    def describe(self) -> dict[str, Any]:
        """The case as anisph reads it: dimension, n, scheme, kernel, solver, boundary, ..."""
        return self._plan().describe()

    def _system(self, spherical: bool):
        import scipy.sparse

        s = self._plan().system(spherical)
        shape = (len(s["indptr"]) - 1, s["columns"])
        a = scipy.sparse.csr_array((s["data"], s["indices"], s["indptr"]), shape=shape)
        self.rows = s["rows"]
        return a, s["rhs"]

    def matrix(self):
        """``(A, b)``: the assembled system on the unknowns (interior and flux particles) as a
        ``scipy.sparse.csr_array`` and its right-hand side; ``self.rows[i]`` is the particle
        of unknown ``i``. The same matrix as ``anisph solve --export-matrix``."""
        return self._system(False)

    def spherical_matrix(self):
        """``(A_S, b)``: the spherical part's matrix (the scheme's two-point part with
        m_S = tr M / D), as :meth:`matrix`."""
        return self._system(True)

    def solve(self, solver: str | None = None, rtol: float | None = None, **options: Any) -> "Result":
        """Solves (the solve plan of ``anisph solve``; ``solver`` and ``rtol`` as in
        ``[solver]``, other keys: preconditioner, max_iterations, restart, deviatoric,
        amg_matrix). Raises :class:`SolverError` if the solver does not converge."""
        plan = self._plan(solver=solver, rtol=rtol, **options)
        level, raw = plan.solve()
        return Result(json.loads(level), _fields(raw, self.dim), list(raw["part_names"]))

    def monotone(self) -> dict[str, Any]:
        """The monotonicity report (``anisph monotone --json``)."""
        return json.loads(self._plan().monotone())


def _number(v: float | None) -> float:
    """A JSON number of the reports; NaN where they have null (no exact solution, no fit)."""
    return float("nan") if v is None else float(v)


@dataclass
class Result:
    """A solve: ``p`` (N,), ``u`` (N, D), the solver's ``iterations`` and ``residual``, the
    relative ``errors`` against an exact solution (NaN without one), ``timings`` in seconds,
    every output field of ``anisph solve`` in ``fields`` and the level's report in ``level``.
    """

    level: dict[str, Any]
    fields: dict[str, np.ndarray]
    part_names: list[str]

    @property
    def p(self) -> np.ndarray:
        return self.fields["p"]

    @property
    def u(self) -> np.ndarray:
        return self.fields["u"]

    @property
    def iterations(self) -> int:
        return self.level["solve"]["iterations"]

    @property
    def residual(self) -> float:
        return self.level["solve"]["residual"]

    @property
    def solver(self) -> str:
        return self.level["solve"]["solver"]

    @property
    def errors(self) -> dict[str, float]:
        """Relative L2 and max errors of p and u (NaN without an exact solution)."""
        return {k: _number(self.level[f"err_{k}"]) for k in ("p", "u", "p_max", "u_max")}

    @property
    def wells(self) -> list[dict[str, Any]]:
        """Each well's ``name``, ``rate``, ``pressure`` (weighted mean over its particles) and
        ``particles``, as ``anisph solve`` prints them."""
        return [dict(w) for w in self.level["wells"]]

    @property
    def boundary_flow(self) -> dict[str, float]:
        """The outflow (the integral of u.n) through each named boundary part."""
        return {p["name"]: p["outflow"] for p in self.level["boundary_flow"]}

    @property
    def balance(self) -> float:
        """|sources - outflow| / the flow's size: the discrete mass balance."""
        return self.level["balance"]["relative"]

    @property
    def timings(self) -> dict[str, float]:
        s = self.level["solve"]
        return {"setup": s["setup_seconds"], "solve": s["solve_seconds"], "total": self.level["seconds"]}


def _problem_tables(cloud: Cloud, problem: Problem, options: Mapping[str, Any]) -> tuple[dict, dict]:
    if not isinstance(cloud, Cloud):
        raise InputError(f"`cloud`: expected an anisph.Cloud, got {type(cloud).__name__}")
    if not isinstance(problem, Problem):
        raise InputError(f"`problem`: expected an anisph.Problem, got {type(problem).__name__}")
    tables, values = problem._tables(cloud.dim, lambda: cloud.points)
    tables = _merge({"dimension": cloud.dim, **cloud._tables}, tables)
    return _merge(tables, _run_changes(options)), values


def discretise(cloud: Cloud, problem: Problem, **options: Any) -> Discretisation:
    """``problem`` on ``cloud``. Options: scheme, kernel, gradient, limiter ("afc": the
    flux-corrected, monotone solve), kappa (h = kappa dx),
    solver, rtol, preconditioner, max_iterations, restart, deviatoric, amg_matrix (the case
    file's keys), and incomplete_support="allow" (interior particles with a cut kernel
    support are meant: a free surface).

    >>> d = anisph.discretise(anisph.lattice(10), anisph.Problem(tensor=1, exact="x*y"))
    >>> a, b = d.matrix()
    >>> a.shape
    (81, 81)
    """
    tables, values = _problem_tables(cloud, problem, options)
    return Discretisation(cloud, tables, values, "anisph.discretise", cloud.dim)


@dataclass
class Study:
    """A convergence study: ``report`` is ``anisph study --json``'s document; ``rows`` one dict
    per row and level (tensor, distribution, n, h, particles, err_p, err_u, alpha_p, alpha_u,
    iterations, seconds); :meth:`frame` the same as a pandas DataFrame."""

    report: dict[str, Any]

    @property
    def rows(self) -> list[dict[str, Any]]:
        out = []
        for row in self.report["rows"]:
            for level in row["levels"]:
                out.append(
                    {
                        "tensor": row["tensor"],
                        "distribution": row["distribution"],
                        "n": level["n"],
                        "h": level["h"],
                        "particles": level["particles"],
                        "err_p": _number(level["err_p"]),
                        "err_u": _number(level["err_u"]),
                        "alpha_p": _number(row["alpha_p"]),
                        "alpha_u": _number(row["alpha_u"]),
                        "iterations": level["solve"]["iterations"],
                        "seconds": level["seconds"],
                    }
                )
        return out

    def frame(self):
        """The rows as a pandas DataFrame (needs pandas)."""
        try:
            import pandas
        except ImportError:
            raise ImportError("Study.frame needs pandas: pip install pandas (Study.rows is the same table as dicts)") from None
        return pandas.DataFrame(self.rows)


def study(what: "Case | Problem", levels: Sequence[int] | None = None, *, cloud: Cloud | None = None, **options: Any) -> Study:
    """A convergence study over ``levels`` (cells per longest side): of a :class:`Case`, or of a
    :class:`Problem` on lattices like ``cloud`` (a :func:`lattice`; default the unit box) refined
    level by level. Options as :func:`discretise`.

    >>> s = anisph.study(anisph.Problem(tensor=1, exact="x*x + y"), levels=[8, 16])
    >>> round(s.report["rows"][0]["alpha_p"]) >= 1
    True
    """
    if isinstance(what, Case):
        return what.study(levels, **options)
    cloud = cloud if cloud is not None else lattice(2)
    if cloud._points is not None:
        raise InputError("`cloud`: a study refines a lattice level by level; given particles are one cloud (use discretise(...).solve())")
    if not levels:
        raise InputError("a study needs `levels` (cells per longest side), e.g. levels=[20, 40, 80]")
    tables, values = _problem_tables(cloud, what, {**options, "levels": levels})
    if values:
        raise InputError("a study needs the tensor, source and Dirichlet data as formulas (values at the particles fit one cloud)")
    tables["particles"].pop("n", None)
    return Study(json.loads(_plan(None, None, "anisph.study", tables, {}).study()))


def monotone(d: Discretisation) -> dict[str, Any]:
    """The monotonicity report of a discretisation (``anisph monotone --json``)."""
    return d.monotone()


class Case:
    """A case file, as ``anisph solve`` and ``anisph study`` read it.

    >>> case = anisph.Case.from_toml("cases/deck_2d.toml")   # doctest: +SKIP
    >>> case.solve(n=40).errors["p"]                         # doctest: +SKIP
    """

    def __init__(self, tables: dict[str, Any], name: str, text: str | None = None):
        self._tables = tables
        self._text = text
        self.name = name
        self._plan({})  # checked now: errors name the file

    def _plan(self, changes: dict):
        return _plan(None, None, self.name, self._tables, changes, self._text)

    @classmethod
    def from_toml(cls, path: str | os.PathLike) -> "Case":
        """Reads the case file at ``path`` (relative paths in it resolve against its folder)."""
        import tomllib

        try:
            with open(path, encoding="utf-8") as f:
                text = f.read()
        except OSError as e:
            raise InputError(f"{path}: {e.strerror}") from None
        return cls.from_text(text, os.fspath(path))

    @classmethod
    def from_text(cls, text: str, name: str = "<text>") -> "Case":
        """A case from TOML text."""
        import tomllib

        try:
            tables = tomllib.loads(text)
        except tomllib.TOMLDecodeError as e:
            raise InputError(f"{name}: {e}") from None
        return cls(tables, name, text)

    @property
    def dim(self) -> int:
        return int(self._tables["dimension"])

    def describe(self, **options: Any) -> dict[str, Any]:
        """The case as anisph reads it (with ``options``)."""
        return self._plan(_run_changes(options)).describe()

    def discretise(self, **options: Any) -> Discretisation:
        """The case at its ``n`` (or ``n=``), with options as :func:`discretise`."""
        changes = _run_changes(options)
        text = self._text if not changes else None
        return Discretisation(None, _merge(self._tables, changes), {}, self.name, self.dim, text)

    def cloud(self, **options: Any) -> Cloud:
        """The case's particles at its ``n`` (or ``n=``)."""
        return Cloud(_merge(self._tables, _run_changes(options)), None, self.dim)

    def solve(self, **options: Any) -> Result:
        """``anisph solve CASE`` (without files): see :meth:`Discretisation.solve`."""
        return self.discretise(**options).solve()

    def study(self, levels: Sequence[int] | None = None, **options: Any) -> Study:
        """``anisph study CASE --json`` (over the case's levels, or ``levels``)."""
        changes = _run_changes({**options, "levels": levels})
        if not levels and not self._tables.get("particles", {}).get("levels"):
            raise InputError(f"{self.name} has no `levels`; give levels=[...]")
        return Study(json.loads(self._plan(changes).study()))
