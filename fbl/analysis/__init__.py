"""Studies built on flights: the simulated K_i boundary (:mod:`fbl.analysis.boundary`), linear theory
(:mod:`fbl.analysis.theory`, batched in :mod:`fbl.analysis.linear_engine`), classical margins
(:mod:`fbl.analysis.frequency_margins`, :mod:`fbl.analysis.simulated_margins`, on the wrappers and the one delay
line of :mod:`fbl.analysis.composition`), E-L's penalty (:mod:`fbl.analysis.penalty`), one bisection for every
boundary and margin search (:mod:`fbl.analysis.bisection`: scalar, batched, signed) and the model-equivalence
study (:mod:`fbl.analysis.equivalence`, its tables and figure in :mod:`fbl.analysis.equivalence_report`).
"""
