"""A box muscle (30 x 10 x 10 mm) with the DFM, fixed at one end, in dynamics: the command
lambda* ramps from 1 (silent) to 0.9 over 50 ms, the free end pulls in and settles where the
fibre stretch sits just above lambda*, the tissue holding the rest of the force."""
import lambdamuscle as lm

mesh = lm.create_fe_mesh(lm.box_mesh(0.03, 0.01, 0.01, 6, 2, 2))
dfm = lm.DFM(sigma_max=1e5, c=112.0, l0=0.03, lambda_star=[(0.0, 1.0), (0.05, 0.9)])
problem = lm.SolidProblem(mesh, [lm.MaterialRegion("all", lm.NeoHookean(mu=5e3, kappa=5e6))],
                          fibres=(1, 0, 0), dirichlet=lm.fixed("xmin"),
                          muscles=[lm.Muscle("box", "all", dfm)],
                          dynamics=lm.Dynamics(1040.0, "backward-euler", rayleigh_alpha=20.0))
lm.run_steps(problem, lm.StepControl(t_end=0.3, dt=0.01))
tip = problem.displacement_at([[0.03, 0.005, 0.005]])[0]
print(f"tip displacement at t = {problem.time:.2f} s: {1e3 * tip[0]:.3f} mm along the fibres")
