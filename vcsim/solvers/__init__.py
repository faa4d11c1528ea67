"""Solvers for the panel pattern: the light-field prefilter (thesis Eq. 7.4, :mod:`~vcsim.solvers.lightfield`;
per colour channel :mod:`~vcsim.solvers.channels`; several eyes at once :mod:`~vcsim.solvers.stacked`)
and the seed's comparison methods (single layer, ch. 4; multilayer, ch. 5; predistortion), one
module per method. :func:`solve` is the one entry point of Eq. 7.4, :func:`solve_method` of every
method ``vcsim solve`` offers (:mod:`~vcsim.solvers.methods`)."""

from vcsim.solvers.lightfield import METHODS, SolveResult
from vcsim.solvers.methods import SOLVE_METHODS, MethodOutcome, solve, solve_method
from vcsim.solvers.multilayer import prefilter_layers, search_separation, solve_multilayer
from vcsim.solvers.predistortion import predistort, solve_predistortion
from vcsim.solvers.singlelayer import prefilter, solve_conventional
from vcsim.solvers.stacked import solve_stacked

__all__ = ["METHODS", "SOLVE_METHODS", "MethodOutcome", "SolveResult",
           "predistort", "prefilter", "prefilter_layers", "search_separation", "solve", "solve_conventional",
           "solve_method", "solve_multilayer", "solve_predistortion", "solve_stacked"]
