"""The face muscles of the Badin face data: read, made cell sets, listed with their element
counts and volumes, and drawn (frontal and lateral views of the fibres over the face).

    python examples/python/08_face_muscles.py [OUT_FOLDER] [DATA_FOLDER]

Writes OUT_FOLDER/face_muscles.png (default: the current folder). The data folder defaults
to ../shared/data/badin-face beside the repository (or $LAMBDAMUSCLE_BADIN_DIR); without
the data the script says so and stops.
"""
import os
import sys
import warnings
from pathlib import Path

import numpy as np

import lambdamuscle as lm

out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(".")
default = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "badin-face"
data = Path(sys.argv[2] if len(sys.argv) > 2 else
            os.environ.get("LAMBDAMUSCLE_BADIN_DIR", default))
if not (data / "badinface_oop_csa_midsagittal.node").exists():
    print(f"skipped: the Badin face data is not at {data}")
    sys.exit(0)

with warnings.catch_warnings(record=True) as caught:   # fibre vertices outside the mesh
    warnings.simplefilter("always", lm.FaceMuscleWarning)
    face = lm.load_badin_face(data)                    # mesh, sets, rings, face muscles
md, muscles = face.mesh, face.muscles
volume = np.abs(lm.mesh.cell_volumes(md.points, md.cells, md.cell_type))
print(f"{len(muscles.muscles)} muscles with fibres, {len(muscles.names)} side-muscles; "
      f"absent: {', '.join(f'{k} ({v})' for k, v in muscles.absent.items())}")
for name in muscles.names:
    cells = md.cell_sets[name]
    rep = face.muscle_report[name]
    print(f"{name}: {len(cells)} cells ({rep['through']} crossed by its fibres), "
          f"{volume[cells].sum() * 1e6:.2f} cm^3, fibres {muscles.length(name) * 1e3:.1f} mm, "
          f"{len(rep['outside'])} vertices outside the mesh")
print(f"{len(caught)} warning(s) about vertices outside the mesh")

# the picture: every muscle's fibres over the face's surface nodes
import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

surface = np.unique(lm.mesh.boundary_face_nodes(md))
skin = md.points[surface] * 1e3
fig, (front, side) = plt.subplots(1, 2, figsize=(12, 6.5))
colours = [*plt.get_cmap("tab10").colors, "black"][: len(muscles.muscles)]
for ax in (front, side):
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)
# frontal: looking at the face, the subject's left (y < 0) on the viewer's right
front.scatter(-skin[:, 1], skin[:, 2], s=1.5, c="0.7", lw=0)
side.scatter(skin[:, 0], skin[:, 2], s=1.5, c="0.7", lw=0)
for colour, m in zip(colours, muscles.muscles, strict=True):
    for k, p in enumerate(muscles.polylines(m)):
        q = p * 1e3
        label = m if k == 0 else None
        front.plot(-q[:, 1], q[:, 2], "-o", color=colour, ms=2.5, lw=2, label=label)
        if p[:, 1].mean() <= 0:    # lateral view of the left side
            side.plot(q[:, 0], q[:, 2], "-o", color=colour, ms=2.5, lw=2)
front.set(title="frontal view (subject's left on the right)", xlabel="-y (mm)",
          ylabel="z (mm, up)")
side.set(title="lateral view, left side (anterior to the left)", xlabel="x (mm, backwards)",
         ylabel="z (mm, up)")
front.legend(loc="lower left", fontsize=8, ncol=2, title="muscle (MAS: no data)")
fig.suptitle("Badin face: fibres of the face muscles (face_muscles_topology_flynn.mac)")
fig.tight_layout()
out.mkdir(parents=True, exist_ok=True)
fig.savefig(out / "face_muscles.png", dpi=110)
print(f"wrote {out / 'face_muscles.png'}")
