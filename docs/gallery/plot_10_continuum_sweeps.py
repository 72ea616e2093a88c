"""
The r and N_s sweeps
====================

Chapter III varies the number of small-grain layers N_s at size ratio 1.5, and the size ratio r
at N_s = 1.5, to see how the descent of the small grains depends on each.
:func:`model.continuum.sweep.run_sweep` runs one sweep (``python -m model continuum-sweep``
writes its files and the figures III.7-III.8); here both, with the advection-diffusion solver.
"""

import matplotlib.pyplot as plt

from model.continuum.sweep import run_sweep

fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
for ax, kind in zip(axes, ("Ns", "r")):
    results, table = run_sweep(kind, workers=1, figures=False, progress=False)
    for res in results:
        value = getattr(res.config, kind)
        ax.semilogx(res.times_tilde[1:], res.z_c_tilde[1:], label=f"{kind} = {value:g}")
        print(f"{kind} = {value:g}: a1 = {res.summary['a1']:.3f}")
    ax.set_xlabel("t~")
    ax.set_title(f"sweep of {kind}")
    ax.legend(fontsize=8)
axes[0].set_ylabel("z~_c (d_l)")
fig.tight_layout()
