"""Feldman's agonist-antagonist pair: two DFM muscles in series between fixed ends, one
junction between them. The reciprocal command r shifts the equilibrium, the co-activation
c stiffens it (lambda*_agonist = 1 + r - c, lambda*_antagonist = 1 - r - c). The 3D result
is compared with the pair's 1D twin (the same laws on lumped muscles).
"""
import lambdamuscle as lm

L0, w = 0.03, 0.003                        # each muscle 30 mm long, 3 x 3 mm section
r, c = 0.05, 0.05                          # commands, in stretch units
base = lm.DFM(sigma_max=1e5, c=lm.C_LITERATURE, l0=L0)
agonist, antagonist = lm.rc_pair(lambda t: r * min(t, 1.0), lambda t: c * min(t, 1.0), base)

md = lm.box_mesh(2 * L0, w, w, 16, 1, 1)   # agonist on x < L0, antagonist beyond
md.cell_sets["agonist"] = lm.cell_set_where(md, lambda x: x[:, 0] < L0, name="agonist")
md.cell_sets["antagonist"] = lm.cell_set_where(md, lambda x: x[:, 0] > L0, name="antagonist")
tissue = lm.NeoHookean(mu=10.0, kappa=1e9)   # a negligible passive tissue (passive off)
problem = lm.SolidProblem(
    lm.create_fe_mesh(md),
    [lm.MaterialRegion("agonist", tissue), lm.MaterialRegion("antagonist", tissue)],
    fibres=(1, 0, 0),
    dirichlet=[lm.Dirichlet("xmin", 0), lm.Dirichlet("xmax", 0), lm.Dirichlet("ymin", 1),
               lm.Dirichlet("zmin", 2)],
    muscles=[lm.Muscle("agonist", "agonist", agonist),
             lm.Muscle("antagonist", "antagonist", antagonist)])
lm.run_steps(problem, lm.StepControl(t_end=1.0, dt=0.1))   # quasi-static: commands ramp in

x_3d = problem.displacement_at([[L0, w / 2, w / 2]])[0, 0] / L0
x_1d = lm.pair_equilibrium(lm.LumpedMuscle(agonist, L0, w * w),
                           lm.LumpedMuscle(antagonist, L0, w * w), t=1.0)
tension = abs(problem.reaction_force("xmax")[0])
print(f"junction x / L0: 3D {x_3d:.6f}, 1D twin {x_1d:.6f} (r = {r}); "
      f"pair tension {1e3 * tension:.1f} mN")
assert abs(x_3d - x_1d) < 0.02 * r   # the 3D pair's lateral contraction: about 1 % of r
