"""The benchmark's methods: ``fit(dataset, **options)`` each, listed by name in :data:`METHODS`."""

from . import algorithm1, behaviour_cloning, kkt_residual, max_likelihood

#: name -> fit(dataset, **options); returns QuadraticCosts, reward callables or an AffineStrategy.
METHODS = {
    "algorithm1": algorithm1.fit,
    "behaviour_cloning": behaviour_cloning.fit,
    "kkt_residual": kkt_residual.fit,
    "max_likelihood": max_likelihood.fit,
}

__all__ = ["METHODS", "algorithm1", "behaviour_cloning", "kkt_residual", "max_likelihood"]
