"""
An advection-diffusion run
==========================

The continuum model of II.71 follows the volume fraction phi^s(z, t) of a layer of small grains
in a bed of large ones: the small grains sink (segregation flux S_r phi (1 - phi), with the closure
of the shear and pressure of the bed) and spread (diffusion D). :func:`model.continuum.run_continuum`
solves it by finite volumes on the DEM bed of chapter III (N_s = 1.5 layers, size ratio 1.5,
80 cells, to t~ = 60000 in units of sqrt(d_l / g)); ``python -m model continuum`` does the same
and writes the CSVs and figures.
"""

import matplotlib.pyplot as plt
import numpy as np

from model.continuum import ContinuumConfig, run_continuum

config = ContinuumConfig().replace(Ns=1.5, r=1.5)  # the DEM bed of chapter III
res = run_continuum(config, solver="advection-diffusion", closure="rousseau", t_end=60000.0)
s = res.summary
print(
    f"{res.solver}, closure {res.closure}: {res.times_tilde.size} stored times, "
    f"{s['wall_s']:.2f} s of solve ({res.solver_info['time_scheme']} time scheme)"
)
print(
    f"centre of mass z~_c: {res.z_c_tilde[0]:.2f} -> {res.z_c_tilde[-1]:.2f} d_l; "
    f"log-descent slope a1 = {s['a1']:.3f} (thesis DEM: 0.68)"
)
print(f"mass change over the run: {abs(res.mass_tilde[-1] / res.mass_tilde[0] - 1):.1e}")

# %%
# phi^s against depth and time (log time), and the centre of mass of the small grains.

fig, (ax, ax_c) = plt.subplots(1, 2, figsize=(10, 4))
t = res.times_tilde[1:]
m = ax.pcolormesh(t, res.z_tilde, res.phi[1:].T, shading="nearest", cmap="viridis")
ax.set_xscale("log")
ax.set_xlabel("t~")
ax.set_ylabel("z~ (d_l)")
fig.colorbar(m, ax=ax, label="phi^s")
ax_c.semilogx(t, res.z_c_tilde[1:], color="k")
ax_c.set_xlabel("t~")
ax_c.set_ylabel("z~_c (d_l)")
ax_c.set_title(f"a1 = {s['a1']:.3f}")
fig.tight_layout()
assert np.isfinite(res.phi).all()
