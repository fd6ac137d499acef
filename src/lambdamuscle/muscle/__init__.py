"""Active muscle laws: the Distributed Feldman Model (DFM) and the Hill-type active stress,
their command signals, activation dynamics, per-quadrature-point history and 1D twins."""
