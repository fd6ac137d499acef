"""``lambdamuscle run --print-defaults``: a complete model file with every key, its default
and what it takes (a runnable model: a box of tissue with a muscle pulling it)."""

DEFAULTS_TOML = '''\
# lambdamuscle model file: every key with its default value. SI units (m, s, Pa, kg/m^3, N);
# numbers of a physical kind also take units as strings: "2.5 kPa", "30 mm", "5 ms".
# Run with: lambdamuscle run MODEL.toml [--out DIR] [--resume DIR] [--set KEY=VALUE]

title = ""                  # shown in progress bars and summary.json
data_folder = "."           # relative file paths below are relative to this folder, which is
                            # itself relative to this file

[mesh]
# exactly one of `file` or `generator`
# file = "muscle.msh"       # anything meshio reads, or an ANSYS .node/.elem pair (name either)
# cell_type = "tetra"       # a mesh file with several cell types: the one to keep
generator = "box"           # "box" | "fusiform" | "lips"
scale = 1.0                 # coordinates are multiplied by this (1e-3 for a mesh in mm)
orientation = "repair"      # "repair": reverse inverted cells; "check": inverted cells are errors

[mesh.parameters]           # of the generator:
# badin-face (data_folder: the Badin face data): ring = "7M", muscle_radius = 0.004; cell
#      sets muscle (the ring) tissue oop_<ring>, the face muscles DAO BUC DLI MENT OOM OOP
#      LLSAN LAO RIS ZYG LLS, each as <name>_left (y < 0) <name>_right and <name> (both),
#      with their fibres (fibres = "mesh"); node sets edge nose zygomatic jaw lips
#      teeth_surface (upper_teeth_surface lower_teeth_surface: above / below the slit)
#      upper_lip_point lower_lip_point
# box: lx, ly, lz (required), nx = 1, ny = 1, nz = 1, cell_type = "hexahedron" (or "tetra",
#      "tetra10"), origin = [0, 0, 0]; node sets xmin xmax ymin ymax zmin zmax, cell set all
# fusiform: length, radius_mid, radius_end (required), n_axial = 8, n_radial = 2, n_circ = 8,
#      cell_type, core = 0.5; node sets xmin xmax lateral, cell set all, fibres along it
# lips: resolution = 2, cell_type, width = 0.09, height = 0.06, depth = 0.02,
#      slit_half_width = 0.025, slit_height = 0.002, oo_inner = 0.004, oo_outer = 0.012,
#      oo_front = 0.002, oo_back = 0.012, lip_front_halfwidth = 0.005; cell sets all tissue
#      orbicularis_oris (with ring fibres), node sets bone outer_edge front upper_lip_front
#      lower_lip_front upper_lip_point lower_lip_point slit_upper slit_lower
lx = 0.01
ly = 0.002
lz = 0.002
nx = 4
ny = 1
nz = 1

# Named sets, defined in order (a set may use earlier ones). Each takes exactly one source:
#   { file = "ids.txt", base = 1 }    ids from a list file (base = 0: 0-based indices)
#   { ids = [1, 2, 3] }               ids (as in the mesh file; else index + 1)
#   { where = "x < 1e-3 and abs(y) <= 2e-3" }   comparisons of x, y, z (metres) joined by
#                                     and/or/not; + - * / ^, abs sqrt min max, pi
#   { box = [[x0, y0, z0], [x1, y1, z1]] }
#   { nearest = [x, y, z] }           the one node (cell centroid) closest to a point
#   { mesh = "name" }                 a set of the mesh file (they are also available as is)
#   { union = ["a", "b"] }   { all = true }   { boundary = true } (nodes / cells on the surface)
# and optionally exclude = ["other", ...] (removed from the set).
[mesh.cell_sets]
# muscle = { where = "x > 0.002" }

[mesh.node_sets]
left = { where = "x < 1e-9" }
right = { where = "x > 0.01 - 1e-9" }

[[materials]]               # one per cell set; every cell needs one
cell_set = "all"
law = "neo-hookean"         # neo-hookean (mu, kappa), mooney-rivlin (c10, kappa, c01, c20),
                            # trans-iso-mooney-rivlin (c1, kappa, c2, c3, c4, c5, lam_max),
                            # blemker (g1, g2, kappa, p1, p2, lofl, lam_max, smax, activation,
                            # g3); all take volumetric = "log" | "quadratic"
parameters = { mu = 5000.0, kappa = 1.0e6 }
# fibres = ...              # laws with fibres: as for muscles (default: the mesh's own)

[[muscles]]                 # active muscles, on any cell set or a union "A+B" of them
name = "muscle"
cell_set = "all"
law = "dfm"                 # "dfm" | "hill"
# dfm: sigma_max (required), k, or c (1/m) with l0 (m), reflex_damping = 0 (s), delay = 0 (s),
#      command_delay = delay, tau = 0 (s), cap = "hill" | "hard" | "none",
#      cap_sharpness = 16, lofl = 1, force_length = "blemker" | "gaussian", gamma = 0.45
# hill: sigma_max (required), lofl = 1, force_length, gamma, force_velocity = true, vmax = 10,
#      af = 0.25, flen = 1.4, tau_act = 0.015, tau_deact = 0.05
parameters = { sigma_max = 1.0e5, k = 3.36 }
# command: dfm: the threshold lambda*(t); hill: the excitation u(t) (or the activation a(t)
# with command_is = "activation"). A number, [[t, v], ...] rows (times increasing), a CSV or
# whitespace table file ("file.csv" or { file = "f.txt", time_column = 0, value_column = 1 }),
# or for dfm Feldman's commands { r = ..., c = ..., role = "agonist" | "antagonist" }
# (lambda* = 1 + r - c or 1 - r - c; r and c themselves numbers, rows or files).
command = [[0.0, 1.0], [1.0, 0.9]]
# command_is = "excitation" # hill only: "excitation" | "activation"
fibres = { constant = [1.0, 0.0, 0.0] }
# fibres: "mesh" (the mesh's own, the default), "ring" or { ring = true, closed = true,
# order = "angle" | "nearest", smooth = false } (a loop through the set's cell centroids),
# { constant = [x, y, z] }, { polyline = "fibre.txt", closed = false, smooth = false }
# (x y z rows in mesh units)

[[boundary]]                # on node sets; several entries allowed
type = "fixed"              # fixed | displacement | nodal-force | traction | pressure
                            # | support | rigid-motion
node_set = "left"
components = "xyz"          # fixed: "xyz", "x", [0, 2], ["x", "z"]
# type = "displacement": component = "x", value = number (m) | [[t, u], ...] | file
# type = "nodal-force": force = [fx, fy, fz] (N, per node), scale = 1.0 (number | rows | file)
# type = "traction": traction = [tx, ty, tz] (Pa, dead load), scale = 1.0
# type = "pressure": pressure = p (Pa, follower, positive pushes in), scale = 1.0
# type = "support": a rigid frictionless one-sided penalty support of the set's boundary
#   faces at their reference position: normal = "facet" | [nx, ny, nz], penalty = k (Pa/m)
#   or modulus = E (Pa) with factor = 100 (k = factor E / h, h the faces' size),
#   origin = [x, y, z] (m: a plane obstacle instead), facing = { direction = [1, 0, 0],
#   min_cos = 0.5 } (only faces whose outward normal points that way), moves_with =
#   "SET" (the obstacle is carried by the rigid-motion entry on node set SET: the lower
#   teeth on the jaw), smoothing = 0 (m: the width of a C1 ramp of the penalty at contact,
#   against Newton cycling at a stiff support)
# type = "rigid-motion": the set's nodes rotate by angle (degrees: number | [[t, deg], ...]
#   | file, piecewise linear) about axis = [0, -1, 0] (right-hand rule; the default makes a
#   positive angle open the jaw with x backwards, z up) through point = [x, y, z] (m) or
#   "badin-condyles" (the Badin face's estimate), plus translation = [[t, dx, dy, dz], ...]

# [[contact]]               # frictionless contact between two boundary surfaces (node sets:
#                           # the boundary faces with all their nodes there); several allowed
# name = "lips"             # unique; the key of the contact results
# surface_a = "upper"       # node set
# surface_b = "lower"       # node set
# facing_a = { direction = [0, 0, -1], min_cos = 0.5 }   # optional face filters
# facing_b = { direction = [0, 0, 1], min_cos = 0.5 }
# method = "augmented-lagrangian"   # or "penalty" (two-pass node-to-surface; fem.contact)
# modulus = 15000.0         # Pa: eps = factor * modulus / h (h the faces' size), or
# factor = 10.0             #   penalty = eps (Pa/m); default 10 (augmented), 100 (penalty)
# penetration_tol = 5e-5    # m: augmented Lagrangian, the largest penetration a step keeps
# max_augmentations = 10    # augmented Lagrangian: multiplier updates a step may take
# two_pass = true           # false: surface_a is the only slave
# search_radius = 0.003     # m (default 1.5 h): pairs within it get tangent entries

[analysis]
type = "quasi-static"       # "quasi-static" | "dynamic"
t_end = 1.0                 # s (pseudo-time when quasi-static)
dt = 0.1                    # first step size (s)
# dt_min = 1e-6 t_end       # smallest step after cut-backs
# dt_max = dt               # largest step after growth
grow = 1.5                  # step growth after easy steps
cut = 0.5                   # step cut after a failed solve
easy_iterations = 4         # an easy step takes at most this many Newton iterations
formulation = "mixed"       # "mixed" (u/p/J) | "displacement"
variations = "invariant"    # material tangents in closed form through the invariants, or
                            # "automatic" (UFL differentiates everything; same tangent, slower)
# quadrature_degree = 2     # default: the element's
# dynamic analyses only (a warning if given for a quasi-static one):
# scheme = "backward-euler" # "backward-euler" (first order, damps high modes; the one that
                            # went furthest on step commands) | "newmark" (no numerical
                            # damping) | "generalized-alpha" (second order, rho_inf)
# rho_inf = 0.8             # generalized-alpha spectral radius at infinity
# density = 1000.0          # kg/m^3, or { cell_set = value, ... } for every material set
# rayleigh_alpha = 0.0      # 1/s (mass-proportional damping)
# rayleigh_beta = 0.0       # s (stiffness-proportional damping)
# initial_acceleration = "consistent"   # "consistent" | "zero"
# predictor = "velocity"    # Newton starts each step at u_n + dt v_n | "acceleration":
                            # + c dt^2 a_n | "none": at u_n
# point_masses = [{ node_set = "right", mass = "5 g" }]   # masses (kg) on node sets, each
                            # shared equally by the set's nodes (a tip load, an attached body)

[analysis.newton]
rtol = 1e-9
atol = 1e-12
stol = 1e-14
max_iterations = 20
line_search = true
min_alpha = 0.015625
divergence_factor = 1e6
tangent = "full"            # "full" (fresh every iteration) | "lagged" (keep it) | "broyden"
lag_ratio = 0.5             # "lagged": refresh when |R| falls by less than this per iteration
max_secant_updates = 20     # "broyden": secant steps kept before the memory restarts
linear_system = "condensed" # without the Dirichlet dofs, p and J condensed out | "free" | "full"
symmetric = "auto"          # a MUMPS LU becomes LDL^T where the matrix is symmetric | "off"
factorisation = "auto"      # symmetric: Cholesky, LDL^T with pivoting where not SPD |
                            # "ldlt" | "cholesky" | "lu"
convergence = "residual"    # |R| <= rtol |R_ref| | "increment": ||du|| <= dtol ||u - u_n|| and
                            # |du . R| <= etol |du_1 . R_0| (FEBio's tests)
dtol = 1e-3                 # "increment": displacement increment tolerance
etol = 1e-2                 # "increment": energy tolerance
dtol_abs = 0.0              # "increment": floors (m, J) of the two tests: ||du|| <=
etol_abs = 0.0              # max(dtol ||u - u_n||, dtol_abs), |du . R| <= max(etol ..., etol_abs)
linearised_step = false     # accept a step after one update when |R_1| <= linearised_rtol |R_0|
linearised_rtol = 1e-2
linearised_accept = "first"  # "any": the same test accepts a step after a later update too
linearised_refresh = false  # a kept tangent that fails the linearised test is refreshed
linear_solver = "direct"    # "iterative": GMRES + fieldsplit Schur (GAMG) | "auto": by size
direct_solver = "mumps"     # "pardiso": MKL PARDISO factorises (1 rank; MUMPS on several)
continuation = "none"       # "pseudo-transient": a step Newton fails at dt <= dt / 8 is redone
                            # by pseudo-transient continuation (past limit points of the path)
petsc_options = { ksp_type = "preonly", pc_type = "lu", pc_factor_mat_solver_type = "mumps" }
                            # a table given here ADDS to these: its keys override them, KEY = ""
                            # removes one; a pc_type other than lu/cholesky drops the preonly
                            # and factor-package defaults (then PETSc's GMRES, unless given)

[output]
# folder = "out/MODEL"      # default out/<model file name>, relative to the current folder
csv_every = 1               # results.csv row every N steps (and the last)
xdmf_every = 10             # fields/ snapshot + displacement.xdmf every N steps; 0: none
checkpoint_every = 0        # checkpoints/ every N steps (and the last); 0: none
keep_checkpoints = 2        # how many to keep
progress = true             # a progress bar on a terminal

[[output.probes]]           # columns of results.csv
name = "tip"                # columns tip_ux tip_uy tip_uz (mean over the set's nodes)
type = "displacement"       # "displacement" | "reaction" (columns NAME_Rx NAME_Ry NAME_Rz, N)
node_set = "right"

[[output.probes]]
name = "wall"
type = "reaction"
node_set = "left"

[inverse]                   # lambdamuscle inverse (the commands for target values)
targets = { "tip.x" = "1 mm" }  # PROBE.x|y|z|kx|ky|kz|protrusion = value (or a table)
controls = []               # "MUSCLE[:lo:hi]", or "r" / "c" of an agonist-antagonist pair
regularisation = "none"     # "activation" (least total) | "coactivation" (preferred c)
regularisation_weight = 1e-3
preferred_coactivation = 0.0
tolerance = 1e-6            # a target is reached within tolerance * its scale
max_evaluations = 60
'''
