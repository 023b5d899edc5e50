"""The Distributional Clauses (DC) / Dynamic DC language: parser, checks, a reference sampler and a
vectorised engine. No Drake here. See docs/dc-language.md.

    from relaff_drake.dc import Program, VectorEngine, ReferenceEngine, probability, expectation
"""

from relaff_drake.dc.builtins import REGISTRY, PredicateRegistry, register_predicate
from relaff_drake.dc.errors import DCError, DCSyntaxError, UndefinedPredicate, VectorizeError
from relaff_drake.dc.program import Program
from relaff_drake.dc.query import expectation, probability
from relaff_drake.dc.reference import ReferenceEngine
from relaff_drake.dc.vectorized import ParticleSet, VectorEngine

__all__ = ["Program", "VectorEngine", "ReferenceEngine", "ParticleSet", "probability", "expectation",
           "register_predicate", "PredicateRegistry", "REGISTRY", "DCError", "DCSyntaxError", "UndefinedPredicate",
           "VectorizeError"]
