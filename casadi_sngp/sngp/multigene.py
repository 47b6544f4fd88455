"""Multi-gene output: the model is a least-squares linear combination of several population nodes.

The hybrid of SNGP and multi-gene GP (MGGP; Searson et al. 2010; in SNGP Kubalík & Babuška's linear
combination of evolved features): the population evolves as before, and the model is

    intercept + Σ_k coefficient_k · node_k,

the nodes (the *genes*, at most ``genes`` of them) chosen among the population's non-constant, finite
nodes by greedy forward selection (orthogonal matching pursuit: at each step the node whose centred
output, orthogonalised against the chosen ones, most reduces the residual), the coefficients by least
squares. The selection stops when one more gene does not lower the penalised fitness

    MSE · (1 + gene_penalty · n_genes),

which is the fitness the hill climber compares. With one gene this is SNGP with linear scaling (the first
pick is the best linearly scaled node).

Evaluation is incremental, as the engine's: a change re-evaluates only the changed node and its
dependents (``Population.smut``); if none of them is a gene and none is a non-constant finite candidate,
the model cannot change and the change is kept without a selection; otherwise the model is the better of
the greedy selection over the changed population and the previous genes refitted, and the change is
kept iff that model is not worse (a new gene set is then pruned by backward elimination) (else ``Population.undo`` restores the population exactly). The model's
:class:`~.expression.Expression` (:meth:`MultiGene.expression`) is a plain graph — every export takes it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .expression import Expression, ExprNode
from .fitness import MSEFitness
from .population import Population

__all__ = ["MultiGene", "GeneModel"]

#: a centred row whose squared norm is below this fraction of its (uncentred) squared norm is constant
_CONSTANT_REL = 1e-11
#: a candidate whose part orthogonal to the chosen genes is below this fraction of its centred norm is
#: collinear with them (it would only fit round-off)
_COLLINEAR_REL = 1e-10


@dataclass(frozen=True)
class GeneModel:
    """A multi-gene model over population nodes: ``intercept + Σ coefficients[k] · outputs[genes[k]]``."""

    genes: tuple[int, ...]
    coefficients: tuple[float, ...]
    intercept: float
    #: training MSE and the penalised fitness the search compares
    mse: float
    fitness: float


class MultiGene:
    """Selection and least-squares fit of the multi-gene model on the targets of an :class:`MSEFitness`."""

    def __init__(self, fitness, genes: int, gene_penalty: float):
        if not isinstance(fitness, MSEFitness):
            raise ValueError(
                f"genes > 1 (a multi-gene model fitted by least squares) needs an MSEFitness; got "
                f"{type(fitness).__name__}")
        self.y = fitness.y
        self.n = self.y.shape[0]
        self._yc = self.y - self.y.mean()
        self.max_genes = int(genes)
        self.penalty = float(gene_penalty)
        #: the current model (set by :meth:`reset`)
        self.model: GeneModel | None = None

    # -------------------------------------------------------------------------------- selection
    def _penalised(self, mse: float, k: int) -> float:
        return mse * (1.0 + self.penalty * k)

    @staticmethod
    def candidates(population: Population) -> list[int]:
        """The nodes a gene can be: variables and non-constant tail nodes with a finite fitness."""
        value, fitness = population._constant_value, population.fitness
        return [j for j in range(population.n_constants, population.size)
                if value[j] is None and fitness[j] < np.inf]

    def select(self, population: Population) -> GeneModel:
        """Greedy forward selection over the population's candidate nodes, then the least-squares fit."""
        cand = self.candidates(population)
        r = self._yc.copy()
        sse = float(r @ r)
        chosen: list[int] = []
        best = self._penalised(sse / self.n, 0)
        if cand:
            with np.errstate(all="ignore"):
                A = population.outputs[cand]
                Ac = A - A.mean(axis=1, keepdims=True)
                norms0 = np.einsum("ij,ij->i", Ac, Ac)
                valid = (norms0 > _CONSTANT_REL * np.einsum("ij,ij->i", A, A)) & np.isfinite(norms0)
                norms = norms0
                for k in range(1, self.max_genes + 1):
                    if not valid.any():
                        break
                    c = Ac @ r
                    gain = np.where(valid, c * c / np.where(valid, norms, 1.0), -1.0)
                    j = int(np.argmax(gain))
                    if not gain[j] > 0 or not self._penalised(max(sse - gain[j], 0.0) / self.n, k) < best:
                        break
                    q = Ac[j] / np.sqrt(norms[j])
                    r = r - (q @ r) * q
                    sse = float(r @ r)
                    best = self._penalised(sse / self.n, k)
                    chosen.append(cand[j])
                    Ac = Ac - np.outer(Ac @ q, q)
                    norms = np.einsum("ij,ij->i", Ac, Ac)
                    valid &= norms > _COLLINEAR_REL * norms0
                    valid[j] = False
        return self.fit(population, chosen)

    def fit(self, population: Population, genes) -> GeneModel:
        """Least-squares coefficients and intercept of the given genes (their current outputs)."""
        genes = tuple(int(g) for g in genes)
        design = np.column_stack([np.ones(self.n), *(population.outputs[g] for g in genes)])
        with np.errstate(all="ignore"):
            if np.all(np.isfinite(design)):
                coef = np.linalg.lstsq(design, self.y, rcond=None)[0]
                residual = self.y - design @ coef
                mse = float(residual @ residual) / self.n
            else:
                coef, mse = np.zeros(len(genes) + 1), np.inf
        if not np.isfinite(mse):
            mse = np.inf
        return GeneModel(genes, tuple(float(c) for c in coef[1:]), float(coef[0]), mse,
                         self._penalised(mse, len(genes)))

    def prune(self, population: Population, model: GeneModel) -> GeneModel:
        """Backward elimination: drop the gene whose removal lowers the penalised fitness most, while one
        does (the forward pass cannot undo an early pick that later ones made redundant)."""
        while len(model.genes) > 1:
            fewer = [self.fit(population, model.genes[:k] + model.genes[k + 1:]) for k in range(len(model.genes))]
            best = min(fewer, key=lambda m: m.fitness)
            if not best.fitness <= model.fitness:
                break
            model = best
        return model

    def reset(self, population: Population) -> float:
        """Select the model of a freshly evaluated population; returns its fitness."""
        self.model = self.prune(population, self.select(population))
        return self.model.fitness

    # -------------------------------------------------------------------------------- search step
    def accept(self, population: Population, dirty) -> bool:
        """After a change that re-evaluated ``dirty``: update the model and return True if it is not
        worse than before the change (the caller undoes the change otherwise; the model then stays)."""
        model = self.model
        dirty = set(dirty)
        touched = any(g in dirty for g in model.genes)
        value, fitness = population._constant_value, population.fitness
        if not touched and not any(value[j] is None and fitness[j] < np.inf for j in dirty):
            return True  # the genes and every candidate row are as they were: the model is unchanged
        new = self.select(population)
        if touched:
            genes = model.genes
            if all(value[g] is None and fitness[g] < np.inf for g in genes):
                refit = self.fit(population, genes)
                if refit.fitness < new.fitness:
                    new = refit
        elif new.fitness > model.fitness:
            return True  # the previous genes are untouched, so the previous model still stands
        if new.fitness <= model.fitness:
            self.model = self.prune(population, new) if new.genes != model.genes else new
            return True
        return False

    # -------------------------------------------------------------------------------- the model graph
    def expression(self, population: Population, model: GeneModel | None = None) -> Expression:
        """``intercept + Σ coefficient·gene`` as one Expression (the genes' graphs shared in one DAG)."""
        model = self.model if model is None else model
        if not model.genes:
            return Expression((ExprNode("const", value=model.intercept),), population.variables)
        nodes, where = population.graph_of(model.genes)
        nodes = list(nodes)
        total = None
        for gene, coefficient in zip(model.genes, model.coefficients):
            nodes.append(ExprNode("const", value=coefficient))
            nodes.append(ExprNode("mul", (len(nodes) - 1, where[gene])))
            if total is not None:
                nodes.append(ExprNode("add", (total, len(nodes) - 1)))
            total = len(nodes) - 1
        nodes.append(ExprNode("const", value=model.intercept))
        nodes.append(ExprNode("add", (total, len(nodes) - 1)))
        return Expression(tuple(nodes), population.variables)
