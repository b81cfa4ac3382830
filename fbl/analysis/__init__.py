"""Studies built on flights: the simulated K_i boundary (:mod:`fbl.analysis.boundary`), linear theory
(:mod:`fbl.analysis.theory`), classical margins (:mod:`fbl.analysis.frequency_margins`,
:mod:`fbl.analysis.simulated_margins`, on the wrappers of :mod:`fbl.analysis.composition`; one bisection,
:mod:`fbl.analysis.bisection`) and the model-equivalence
study (:mod:`fbl.analysis.equivalence`).
"""
