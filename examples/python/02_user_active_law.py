"""A user-defined active law, in the same solver as the DFM and the Hill muscle.

A law is a dataclass of its parameters implementing ``lm.ActiveLaw``: ``realise(points)``
returns an ``lm.ActiveStress`` that gives the fibre traction s(lam) in UFL and keeps its
own state. Here a linear force-length actuator with a first-order activation rise,

    s = sigma_max a(t) (2 - lam),    a(t) = 1 - exp(-t / rise_time),

checked against the closed-form homogeneous uniaxial answer of a neo-Hookean cube.
"""
from dataclasses import dataclass
from math import exp

import numpy as np

import lambdamuscle as lm
from lambdamuscle import analytic


@dataclass
class LinearActuator(lm.ActiveLaw):
    sigma_max: float
    rise_time: float = 0.1

    def realise(self, points):
        return LinearActuatorStress(self, points)


class LinearActuatorStress(lm.ActiveStress):
    def __init__(self, law, points):
        self.law = law
        self.p = points.parameters(law)     # the numbers as UFL constants: p.sigma_max
        self.a = points.constant(0.0)       # a(t), set before each solve

    def stress(self, lam):
        return self.p.sigma_max * self.a * (2.0 - lam)

    def on_time(self, t):
        self.a.value = 1.0 - exp(-t / self.law.rise_time)


L, stretch = 1e-3, 1.2
law = LinearActuator(sigma_max=2e4)
mesh = lm.create_fe_mesh(lm.box_mesh(L, L, L, 2, 2, 2))
problem = lm.SolidProblem(
    mesh, [lm.MaterialRegion("all", lm.NeoHookean(mu=1e3, kappa=1e6))], fibres=(1, 0, 0),
    dirichlet=[lm.Dirichlet("xmin", 0), lm.Dirichlet("ymin", 1), lm.Dirichlet("zmin", 2),
               lm.Dirichlet("xmax", 0, lambda t: (stretch - 1.0) * L * min(t / 0.1, 1.0))],
    muscles=[lm.Muscle("actuator", "all", law)])
lm.run_steps(problem, lm.StepControl(t_end=0.2, dt=0.05))

P11 = problem.reaction_force("xmax")[0] / L**2     # first Piola stress, Pa
a = 1.0 - exp(-0.2 / law.rise_time)
ref = analytic.uniaxial("neo-hookean", dict(mu=1e3, kappa=1e6), np.array([stretch]),
                        extra_fibre_stress=lambda lam: 2e4 * a * (2.0 - lam)).P11[0]
print(f"P11 FE {P11:.6g} Pa, closed form {ref:.6g} Pa, relative difference "
      f"{abs(P11 - ref) / abs(ref):.1e}")
assert abs(P11 - ref) < 1e-6 * abs(ref)
