#!/usr/bin/env python3
"""The library's import graph must run downwards only.

Reads every `crate::` and `super::` path in crates/anisph/src (in `use` lines and in code;
comments are skipped), resolves it to the file that defines the item (following `pub use`
re-exports of a module's `mod.rs`), and fails if

* a top-level module imports one above it in LAYERS, or
* the files inside one module import each other in a circle (a module's `mod.rs` may name
  its children; a child may not import its siblings in a cycle).

Run by `.ci/run`; `python3 .ci/layers.py --graph` prints the file graph.
"""
import collections
import os
import re
import sys

ROOT = os.path.join(os.path.dirname(__file__), "..", "crates", "anisph", "src")

# bottom to top: a module may import those before it, never those after
LAYERS = [
    "error", "geometry", "domain", "memory", "kernel", "linalg", "neighbours", "cloud", "problem",
    "operators", "scheme", "assembly", "solve", "analysis", "io", "lib",
]


def modules():
    """{module path tuple: file}; lib.rs is ()."""
    out = {}
    for d, _, fs in os.walk(ROOT):
        for f in fs:
            if f.endswith(".rs"):
                p = os.path.join(d, f)
                parts = os.path.relpath(p, ROOT)[:-3].split(os.sep)
                if parts[-1] in ("mod", "lib"):
                    parts = parts[:-1]
                out[tuple(parts)] = p
    return out


def strip(src):
    # unit tests may import anything; they sit at the end of a file by convention
    cut = re.search(r"#\[cfg\(test\)\]\s*mod\s+\w+\s*\{", src)
    if cut:
        src = src[: cut.start()]
    src = re.sub(r"/\*.*?\*/", "", src, flags=re.S)
    src = re.sub(r"//[^\n]*", "", src)
    return re.sub(r'"(\\.|[^"\\])*"', '""', src)


def reexports(mods):
    """{(module, name): child module} for `pub use child::{Name, ...}` in a mod.rs or lib.rs."""
    out = {}
    for mod, p in mods.items():
        src = strip(open(p).read())
        for m in re.finditer(r"pub(?:\(crate\))?\s+use\s+([a-z_][a-z0-9_]*)::(\{[^}]*\}|[A-Za-z_][A-Za-z0-9_]*)", src):
            child, names = m.group(1), m.group(2).strip("{}")
            if mod + (child,) not in mods:
                continue
            for n in names.split(","):
                n = n.strip().split(" as ")[-1].strip()
                if n:
                    out[(mod, n)] = mod + (child,)
    return out


def resolve(mods, rex, segs):
    """The file module that `segs` (from the crate root) names."""
    best = ()
    for k in range(len(segs), -1, -1):
        if tuple(segs[:k]) in mods:
            best = tuple(segs[:k])
            break
    # follow re-exports: mod::Name where Name comes from a child
    while len(segs) > len(best) and (best, segs[len(best)]) in rex:
        best = rex[(best, segs[len(best)])]
    return best


def graph():
    mods = modules()
    rex = reexports(mods)
    edges = collections.defaultdict(set)
    for mod, p in mods.items():
        src = strip(open(p).read())
        here = list(mod)
        parent = here[:-1]
        refs = []
        for m in re.finditer(r"\b(crate|super)((?:::[A-Za-z_][A-Za-z0-9_]*)+)", src):
            base = [] if m.group(1) == "crate" else parent
            refs.append(base + m.group(2).split("::")[1:])
        for m in re.finditer(r"\buse\s+(crate|super)::((?:[a-z_][a-z0-9_]*::)*)\{([^}]*)\}", src):
            base = ([] if m.group(1) == "crate" else parent) + [s for s in m.group(2).split("::") if s]
            for item in m.group(3).split(","):
                seg = [s.strip() for s in item.strip().split("::") if s.strip() and s.strip() != "self"]
                if seg:
                    refs.append(base + [seg[0].split(" as ")[0].strip()] + seg[1:])
        for segs in refs:
            t = resolve(mods, rex, segs)
            if t != mod:
                edges[mod].add(t)
    return mods, edges


def top(m):
    return m[0] if m else "lib"


def main():
    mods, edges = graph()
    name = lambda t: "/".join(t) or "lib"
    if "--graph" in sys.argv:
        for m in sorted(edges):
            print(name(m), "->", ", ".join(sorted(name(t) for t in edges[m])))
        return 0
    errors = []
    rank = {l: i for i, l in enumerate(LAYERS)}
    for m, ts in edges.items():
        for t in ts:
            a, b = top(m), top(t)
            if a == b:
                continue
            if a not in rank or b not in rank:
                errors.append(f"{name(m)}: module `{a if a not in rank else b}` is not in LAYERS")
            elif rank[b] > rank[a]:
                errors.append(f"{name(m)} imports {name(t)}: `{b}` is above `{a}` in the layers")
    # cycles among the files of one module (children of the same parent, and deeper)
    files = [m for m in mods if m]
    index, low, stack, on, sccs = {}, {}, [], set(), []
    counter = [0]

    def same_module(a, b):
        return a[:1] == b[:1] and a != b[:-1] and b != a[:-1]

    def connect(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in edges.get(v, ()):
            if w not in mods or not w or not same_module(v, w):
                continue
            if w not in index:
                connect(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            scc = []
            while True:
                w = stack.pop()
                on.discard(w)
                scc.append(w)
                if w == v:
                    break
            if len(scc) > 1:
                sccs.append(scc)

    sys.setrecursionlimit(10000)
    for v in files:
        if v not in index:
            connect(v)
    for scc in sccs:
        errors.append("files import each other in a circle: " + ", ".join(sorted(name(s) for s in scc)))
    for e in sorted(set(errors)):
        print("layers:", e)
    if errors:
        return 1
    print(f"layers: {len(mods)} files, imports run downwards only ({' < '.join(LAYERS)})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
