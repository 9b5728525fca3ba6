"""Generators of small models with hard (deterministic) structure, for testing the engine.

:func:`pedigree_model` builds a *linkage-style* genetic pedigree in the form of the UAI "Pedigree"
instances (superlink's encoding): per individual and locus a paternal and a maternal allele
variable, per non-founder and locus two binary *selector* variables saying which of the parent's
two alleles was transmitted, selectors of consecutive loci linked by a recombination fraction, and
an observed unordered genotype per individual and locus. Transmission and genotype tables are 0/1
(Mendelian), so BP messages are full of exact zeros; the evidence is a forward sample of the model
itself, so its true probability is positive.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from semgraph.chaingraph.factor_graph import FactorGraph


@dataclass
class Pedigree:
    """A generated pedigree model: the factor graph (evidence set) and what was generated."""

    graph: FactorGraph
    parents: dict[int, tuple[int, int]]  # child -> (father, mother); founders absent
    n_individuals: int
    n_loci: int
    n_alleles: int
    observed: list[str]  # names of the observed genotype variables


def _genotype_index(a: int, b: int, k: int) -> int:
    """Index of the unordered genotype {a, b} among the k (k + 1) / 2 of them (a, b < k)."""
    a, b = min(a, b), max(a, b)
    return a * k - a * (a - 1) // 2 + (b - a)


def transmission_table(k: int) -> np.ndarray:
    """``T[child, paternal, maternal, selector]``: 1 where the child's allele is the parent's paternal
    (selector 0) or maternal (selector 1) allele, else 0. Shape ``(k, k, k, 2)``."""
    t = np.zeros((k, k, k, 2))
    for p in range(k):
        for m in range(k):
            t[p, p, m, 0] = 1.0
            t[m, p, m, 1] = 1.0
    return t


def genotype_table(k: int) -> np.ndarray:
    """``G[paternal, maternal, genotype]``: 1 where ``genotype`` is the unordered pair. Shape
    ``(k, k, k (k + 1) / 2)``."""
    n = k * (k + 1) // 2
    g = np.zeros((k, k, n))
    for a in range(k):
        for b in range(k):
            g[a, b, _genotype_index(a, b, k)] = 1.0
    return g


def pedigree_model(n_founders: int = 4, n_children: int = 8, n_loci: int = 3, n_alleles: int = 2, *,
                   observed_fraction: float = 0.6, theta: float = 0.1, seed: int = 0) -> Pedigree:
    """A random pedigree of ``n_founders`` founders and ``n_children`` children (each of a random
    pair of earlier individuals, so marriages and half-sibs make loops), ``n_loci`` linked loci of
    ``n_alleles`` alleles (random allele frequencies per locus), recombination fraction ``theta``
    between consecutive loci. A forward sample fixes the genotypes; a random ``observed_fraction``
    of the (individual, locus) genotypes is set as hard evidence."""
    if n_founders < 2:
        raise ValueError("a pedigree needs at least 2 founders")
    if not 0.0 < theta < 0.5:
        raise ValueError(f"theta must be in (0, 0.5), got {theta}")
    rng = np.random.default_rng(seed)
    k, L = int(n_alleles), int(n_loci)
    n = n_founders + n_children
    parents: dict[int, tuple[int, int]] = {}
    for c in range(n_founders, n):
        f, m = rng.choice(c, size=2, replace=False)
        parents[c] = (int(f), int(m))
    freqs = rng.dirichlet(np.full(k, 2.0), size=L)
    g = FactorGraph()
    T, G = transmission_table(k), genotype_table(k)
    rec = np.array([[1 - theta, theta], [theta, 1 - theta]])
    # forward sample: alleles[i, l, 0 paternal / 1 maternal], selectors[i, l, 0 from father / 1 mother]
    alleles = np.zeros((n, L, 2), dtype=np.int64)
    sel = np.zeros((n, L, 2), dtype=np.int64)
    for i in range(n):
        for l in range(L):
            for side in (0, 1):
                g.add_variable(f"a{i}_{l}_{'pm'[side]}", k)
            g.add_variable(f"g{i}_{l}", k * (k + 1) // 2)
            g.add_factor([f"a{i}_{l}_p", f"a{i}_{l}_m", f"g{i}_{l}"], G)
            if i in parents:
                for side in (0, 1):
                    s = g.add_variable(f"s{i}_{l}_{'pm'[side]}", 2)
                    par = parents[i][side]
                    g.add_factor([f"a{i}_{l}_{'pm'[side]}", f"a{par}_{l}_p", f"a{par}_{l}_m", s], T)
                    if l == 0:
                        g.add_factor([s], [0.5, 0.5])
                        sel[i, l, side] = rng.integers(0, 2)
                    else:
                        g.add_factor([f"s{i}_{l - 1}_{'pm'[side]}", s], rec)
                        prev = sel[i, l - 1, side]
                        sel[i, l, side] = prev if rng.random() > theta else 1 - prev
                    alleles[i, l, side] = alleles[par, l, sel[i, l, side]]
            else:
                for side in (0, 1):
                    g.add_factor([f"a{i}_{l}_{'pm'[side]}"], freqs[l])
                    alleles[i, l, side] = rng.choice(k, p=freqs[l])
    observed = []
    for i in range(n):
        for l in range(L):
            if rng.random() < observed_fraction:
                name = f"g{i}_{l}"
                g.set_evidence(name, _genotype_index(int(alleles[i, l, 0]), int(alleles[i, l, 1]), k))
                observed.append(name)
    return Pedigree(g, parents, n, L, k, observed)
