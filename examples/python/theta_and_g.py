"""A study of one shape with polyrsa's Python API: a series of saturated packings, theta with its
standard error as the packings accumulate, and the pair correlation g(r) of the pooled series.

    pip install ./python matplotlib      # from the repository root
    python examples/python/theta_and_g.py [OUT_FOLDER]

It writes OUT_FOLDER (default examples/python/out) with the run folders, the last packing as
GSD (for OVITO and HOOMD-blue; HOOMD-blue reads it back when it is installed) and
theta_and_g.png (the picture committed beside this file was made by it, on the CPU). Without
the package, or without matplotlib, it says so and exits.
"""

import math
import os
import sys

try:
    import numpy as np
    import polyrsa
except ImportError as missing:
    print(f"skipped: the polyrsa package is not installed ({missing}); pip install ./python")
    sys.exit(0)
try:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
except ImportError:
    print("skipped: matplotlib is not installed (pip install matplotlib)")
    sys.exit(0)

SHAPE, WORLD, COLLECTORS = "dimer_x05", 40, 24

out = sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), "out")
os.makedirs(out, exist_ok=True)

# the series: seeds 0..COLLECTORS-1, each packing as it finishes (GPU if one works, else CPU)
thetas = []
for packing in polyrsa.series(SHAPE, world=WORLD, collectors=COLLECTORS):
    assert packing.saturated
    thetas.append(packing.theta)
    print(packing)
thetas = np.array(thetas)
n = np.arange(1, len(thetas) + 1)
mean = np.cumsum(thetas) / n
se = np.array([thetas[:k].std(ddof=1) / math.sqrt(k) if k > 1 else np.nan for k in n])

# the same series as `polyrsa run --collectors N` writes it, for g(r) (polyrsa analyze's numbers)
folder = os.path.join(out, "series")
if not os.path.exists(os.path.join(folder, "results.json")):
    for seed in range(COLLECTORS):
        polyrsa.pack(SHAPE, world=WORLD, seed=seed, out=os.path.join(folder, f"seed-{seed}"))
analysis = polyrsa.analyze(
    [os.path.join(folder, f"seed-{seed}") for seed in range(COLLECTORS)], r_max=4.0
)
r_over_d, g = analysis["g_r"]["r_over_diameter"], analysis["g_r"]["g"]

# the last packing as GSD, for OVITO (File > Load File: the polydisks are drawn from the file's
# SphereUnion shape) and HOOMD-blue (hoomd.Simulation.create_state_from_gsd starts from it)
gsd_folder = os.path.join(out, "last-gsd")
if not os.path.exists(os.path.join(gsd_folder, "packing.gsd")):
    packing.save(gsd_folder, format="gsd")
gsd_file = os.path.join(gsd_folder, "packing.gsd")
print(f"wrote {gsd_file}: open it in OVITO, or in HOOMD-blue:")
print(f"    sim = hoomd.Simulation(device=hoomd.device.CPU()); sim.create_state_from_gsd({gsd_file!r})")
try:
    import hoomd

    sim = hoomd.Simulation(device=hoomd.device.CPU())
    sim.create_state_from_gsd(filename=gsd_file)
    print(f"HOOMD-blue read {sim.state.N_particles} particles from it")
except ImportError:
    print("(HOOMD-blue is not installed here: not tried)")

fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4.2))
left.errorbar(n, mean, yerr=se, fmt="o-", ms=3, capsize=2, color="tab:blue")
t = analysis["theta"]
left.axhline(t["mean"], color="gray", lw=0.8, ls="--")
left.set_xlabel("packings")
left.set_ylabel("theta (mean +- standard error)")
left.set_title(f"{SHAPE}, {WORLD}^2 cells: theta = {t['mean']:.4f} +- {t['se']:.4f}")
right.plot(r_over_d, g, color="tab:red", lw=1)
right.axhline(1.0, color="gray", lw=0.8, ls="--")
right.set_xlabel("r / enclosing diameter")
right.set_ylabel("g(r)")
right.set_title(f"pair correlation, {COLLECTORS} saturated packings pooled")
fig.tight_layout()
picture = os.path.join(out, "theta_and_g.png")
fig.savefig(picture, dpi=110)
print(f"wrote {picture}")
