"""The symbolic backend behind the registry: constraints, fields, drift and mechanics as
expressions (:mod:`spec`), compiled by sympy to numpy and C (:mod:`compile`), cached as the
generated module's text."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from motionsketch_cli.backends.base import Backend
from motionsketch_cli.backends.symbolic import compile as compiler
from motionsketch_cli.backends.symbolic.generated import LIE_DEPTH, GeneratedModel
from motionsketch_cli.backends.symbolic.geometry import build_geometry
from motionsketch_cli.backends.symbolic.spec import SECTIONS, parse
from motionsketch_cli.lazy import library

if TYPE_CHECKING:
    import sympy as sp

    from motionsketch_cli.model.base import Model
    from motionsketch_cli.spec.problem import Problem
    from motionsketch_cli.spec.settings import NativeOptions
    from motionsketch_cli.spec.yaml import Fields
else:
    sp = library("sympy")

#: ``msketch check`` prints G's entries simplified up to this many operations (as they are
#: beyond).
SIMPLIFY_MAX_OPS = 400


class SymbolicBackend(Backend):
    """Problems written as expressions (the default backend)."""

    name = "symbolic"
    sections = SECTIONS

    def parse(self, fields: Fields, text: str, source: str) -> Problem:
        return parse(fields, text, source)

    def build(self, problem: Problem, *, native: NativeOptions | None = None,
              lie_depth: int | None = None) -> GeneratedModel:
        _expressions(problem)
        return compiler.compile_model(problem.system, problem, native=native,
                                      lie_depth=LIE_DEPTH if lie_depth is None else lie_depth)

    def code_key(self, problem: Problem, lie_depth: int | None = None) -> list:
        _expressions(problem)
        return compiler.code_key(problem.system, problem,
                                 LIE_DEPTH if lie_depth is None else lie_depth)

    def save(self, model: Model) -> dict[str, Any]:
        return {"facts": model.facts(), "source": model.source}

    def restore(self, body: dict[str, Any], native: NativeOptions | None = None
                ) -> GeneratedModel:
        source = body["source"]
        if not isinstance(source, str):
            raise ValueError("its source is not text")
        return compiler.from_source(source, body["facts"], native)

    def describe(self, problem: Problem, model: Model) -> list[str]:
        """F_c, F_f (or f0 and F_d) and, outside the projector form, G entry by entry."""
        _expressions(problem)
        geometry = build_geometry(problem.system, problem)
        drifting = geometry.f0 is not None
        frames = [("F_c (columns: inadmissible " + ("directions)" if drifting else "covectors)"),
                   geometry.Fc)]
        if model.p:
            frames.append(("F_d (columns: actuated fields)" if drifting else
                           "F_f (columns: admissible fields)", geometry.Ff))
        if drifting:
            frames.insert(0, ("f0 (the drift)", geometry.f0))
        lines = []
        for label, matrix in frames:
            lines += [f"\n{label} =", sp.pretty(matrix, use_unicode=True, num_columns=10**4)]
        if problem.form == "projector":
            return lines
        names = problem.state_names
        lines.append(f"\nG = {'F D F^T' if problem.form == 'seed' else 'F^-T D F^-1'}, "
                     f"D = diag({', '.join(['k'] * model.m + ['1'] * model.p)}):")
        G = geometry.metric()
        for i in range(problem.n):
            for j in range(i, problem.n):
                # simplify only what is small: its cost grows steeply with the expression
                g = (sp.simplify(G[i, j]) if sp.count_ops(G[i, j]) <= SIMPLIFY_MAX_OPS
                     else G[i, j])
                lines.append(f"  G[{names[i]},{names[j]}] = {g}")
        return lines


def _expressions(problem: Problem) -> None:
    """Refuse a problem without its expressions (restored from the compile cache)."""
    if problem.system is None:
        raise ValueError(f"{problem.name} was restored from the compile cache without its "
                         "expressions; load it with load_problem to rebuild its geometry")
