"""Marginals of a UAI model by loopy belief propagation, checked against exact inference.

Writes a small loopy model (a 4 x 4 Ising-style grid) in the UAI format, reads it back as any UAI
file would be read, applies evidence and compares the marginals of loopy BP with those of the exact
junction tree.  Pass a ``.uai`` file of your own (e.g. one of the UAI 2014 instances in the data
folder; its ``MODEL.uai.evid`` is applied when present) to run on it instead.  Usage::

    python examples/bp_on_uai.py [MODEL.uai]
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

from semgraph.chaingraph import FactorGraph, Variable, exact_is_cheap, infer
from semgraph.chaingraph.formats import FormatError, read_uai, read_uai_evidence_samples, write_uai


def grid_model(n: int = 4, coupling: float = 0.6, seed: int = 0) -> FactorGraph:
    """A binary ``n x n`` grid: random fields and attractive pairwise couplings (log-domain weights)."""
    rng = np.random.default_rng(seed)
    var = {(i, j): Variable.with_cardinality(f"x{i}_{j}", 2) for i in range(n) for j in range(n)}
    graph = FactorGraph()
    for (i, j), v in var.items():
        h = rng.normal(scale=0.5)
        graph.add_factor([v], np.exp([h, -h]))
        for di, dj in ((1, 0), (0, 1)):
            if (i + di, j + dj) in var:
                w = np.exp(coupling * np.array([[1.0, -1.0], [-1.0, 1.0]]))
                graph.add_factor([v, var[i + di, j + dj]], w)
    return graph


def main(argv: list[str]) -> int:
    if argv:
        try:
            graph = read_uai(argv[0])
            evid = Path(argv[0] + ".evid")
            if evid.exists():  # the UAI convention: MODEL.uai.evid next to the model
                graph.update_evidence(read_uai_evidence_samples(evid, graph)[0])
        except (OSError, FormatError) as exc:
            print(f"cannot read {argv[0]}: {exc}", file=sys.stderr)
            return 2
        print(f"{argv[0]}: {len(graph.variables)} variables, {len(graph.factors)} factors, "
              f"{len(graph.evidence)} observed")
    else:
        path = Path(tempfile.mkdtemp()) / "grid.uai"
        write_uai(grid_model(), path)
        graph = read_uai(path)
        graph.set_evidence(graph.variables[0].name, 1)   # observe one corner
        print(f"{path}: 4 x 4 binary grid, {len(graph.factors)} factors, x0_0 observed = 1")
    bp = infer(graph, method="bp")
    print(f"BP: {bp.iterations} iterations, converged {'yes' if bp.converged else 'NO'}")
    if not exact_is_cheap(graph):
        print("exact inference is too large for this model: BP marginals only")
        return 0 if bp.converged else 1
    exact = infer(graph, method="exact")
    err = max(float(np.abs(bp.marginals[v.name] - exact.marginals[v.name]).max()) for v in graph.variables)
    print(f"largest |P_BP - P_exact| over all variables and states: {err:.2e}")
    for v in graph.variables[:4]:
        print(f"  P({v.name}) BP {np.round(bp.marginals[v.name], 4)}  exact {np.round(exact.marginals[v.name], 4)}")
    return 0 if bp.converged else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
