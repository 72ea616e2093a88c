"""
The three-phase model against advection-diffusion
=================================================

The 1D three-phase model (II.2, appendix A: small grains, large grains and fluid, each with its
momentum balance, solved with PISO) does not assume the segregation flux: it follows from the
phases' forces. Chapter III finds both continuum models "almost superimposed"; here both run on
the same bed with the rousseau closure, and their centres of mass and final profiles are compared.
"""

import matplotlib.pyplot as plt
import numpy as np

from model.continuum import ContinuumConfig, run_continuum

config = ContinuumConfig().replace(Ns=1.5, r=1.5)  # the DEM bed of chapter III
runs = {
    solver: run_continuum(config, solver=solver, closure="rousseau", t_end=60000.0)
    for solver in ("advection-diffusion", "multiphase")
}
ad, mp = runs["advection-diffusion"], runs["multiphase"]
zc_mp = np.interp(ad.times_tilde, mp.times_tilde, mp.z_c_tilde)
late = ad.times_tilde >= 1000
print(
    f"max |z~_c(multiphase) - z~_c(advection-diffusion)| for t~ >= 1000: "
    f"{np.abs(zc_mp - ad.z_c_tilde)[late].max():.3f} d_l"
)
for name, res in runs.items():
    print(f"{name}: a1 = {res.summary['a1']:.3f}")

# %%
# Centres of mass against time, and the profiles at the last time.

fig, (ax, ax_p) = plt.subplots(1, 2, figsize=(10, 4))
for name, res in runs.items():
    ax.semilogx(res.times_tilde[1:], res.z_c_tilde[1:], label=name)
    ax_p.plot(res.phi[-1], res.z_tilde, label=name)
ax.set_xlabel("t~")
ax.set_ylabel("z~_c (d_l)")
ax.legend(fontsize=8)
ax_p.set_xlabel("phi^s at t~ = 60000")
ax_p.set_ylabel("z~ (d_l)")
ax_p.legend(fontsize=8)
fig.tight_layout()
