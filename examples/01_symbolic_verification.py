# %% [markdown]
# # Symbolic verification of the point-mass model
#
# The workbench derives the equations of motion M mu_dot + C mu + G = tau (Eq. 21) of the
# two vehicles and the payload from the kinetic and potential energy alone (CasADi does
# the differentiation). This example
#
# 1. prints M, C mu and G symbolically at a formation you choose (vehicle 2 at the origin,
#    vehicle 1 at gamma_bar, NED m; the swing angle zeta and the parameters m, m_l, L, g
#    stay symbols);
# 2. compares the exact Jacobian of the model at the hover of that formation (and at
#    random ones) with the closed forms of the paper's Appendix 2;
# 3. exports M, C mu and G as a LaTeX document.
#
# Run: `python examples/01_symbolic_verification.py [--gamma-bar GX GY GZ] [--short]
# [--out DIR]`.

# %%
import time

import numpy as np
import sympy as sp
from _common import options, save

from slungload.analysis.plots import new_figure
from slungload.model.appendix import appendix_matrices
from slungload.model.export import MU_SYMBOLS, P_SYMBOLS, casadi_to_sympy, export_model
from slungload.model.linear import linearize
from slungload.model.pointmass import STATE_NAMES, pointmass_model
from slungload.params import Formation, PointMassParams


def _extra(parser):
    parser.add_argument("--gamma-bar", type=float, nargs=3, default=[0.0, 10.0, 0.0],
                        metavar=("GX", "GY", "GZ"), help="r1 - r2 at hover, NED m")


args = options("01_symbolic_verification", "Symbolic verification of the model", _extra)
gamma_bar = tuple(args.gamma_bar)
params = PointMassParams(vehicle_mass_kg=70.0, payload_mass_kg=100.0, cable_length_m=15.0)
print(f"formation gamma_bar = {list(gamma_bar)} m; m = {params.vehicle_mass_kg} kg, "
      f"m_l = {params.payload_mass_kg} kg, L = {params.cable_length_m} m")

# %% [markdown]
# ## M, C mu and G at the chosen formation
# lambda = [r1, r2, zeta] with r2 = 0 and r1 = gamma_bar (exact rationals); sympy
# simplifies each entry. C mu is printed for a pure swing (only zeta_dot non-zero): the
# centripetal terms.

# %%
model = pointmass_model()
zeta = sp.Symbol("zeta", real=True)
lam = [*(sp.nsimplify(v) for v in gamma_bar), 0, 0, 0, zeta]
start = time.perf_counter()
(M,) = casadi_to_sympy(model.mass_matrix, [lam, P_SYMBOLS])
M = M.applyfunc(sp.simplify)
(G,) = casadi_to_sympy(model.gravity, [lam, P_SYMBOLS])
G = G.applyfunc(sp.simplify)
swing_only = [0] * 6 + [MU_SYMBOLS[6]]
(C_mu,) = casadi_to_sympy(model.coriolis, [lam, swing_only, P_SYMBOLS])
C_mu = C_mu.applyfunc(sp.simplify)
print(f"simplified in {time.perf_counter() - start:.1f} s")
names = [n for n in STATE_NAMES[:7]]
print("\nM(lambda) (7x7, symmetric), non-zero entries of the upper triangle:")
for i in range(7):
    for j in range(i, 7):
        if M[i, j] != 0:
            print(f"  M[{names[i]}, {names[j]}] = {M[i, j]}")
print("\nG(lambda):")
for i in range(7):
    print(f"  G[{names[i]}] = {G[i]}")
print("\nC(lambda, mu) mu for mu = [0, 0, 0, 0, 0, 0, zetadot]:")
for i in range(7):
    print(f"  (C mu)[{names[i]}] = {C_mu[i]}")

# The swing inertia at hover must be the payload's: m_l ||l||^2, ||l||^2 = L^2 - gamma^2/4
m_sym, ml_sym, L_sym, g_sym, _ = P_SYMBOLS
values = {m_sym: params.vehicle_mass_kg, ml_sym: params.payload_mass_kg,
          L_sym: params.cable_length_m, g_sym: params.g_m_s2, zeta: 0}
inertia = float(M[6, 6].subs(values))
expected = params.payload_mass_kg * (params.cable_length_m**2 - np.dot(gamma_bar, gamma_bar) / 4)
print(f"\nswing inertia M[zeta, zeta] at hover: {inertia:.6g} kg m^2 "
      f"(m_l (L^2 - |gamma_bar|^2/4) = {expected:.6g})")

# %% [markdown]
# ## The exact Jacobian against Appendix 2
# `linearize` differentiates the model exactly (CasADi) at the hover; Appendix 2 gives
# the non-zero entries of A and B in closed form (payload drag d = 0).

# %%
def compare_appendix(p: PointMassParams, gb) -> tuple[float, float, np.ndarray, np.ndarray]:
    """(max relative error on Appendix 2's non-zero entries, max |entry| where it has a
    zero relative to the largest entry, A, relative error of A)."""
    lin = linearize(p, Formation(gamma_bar_m=tuple(gb)))
    a_ref, b_ref = appendix_matrices(p.vehicle_mass_kg, p.payload_mass_kg, p.cable_length_m,
                                     p.g_m_s2, gb)
    worst, zero = 0.0, 0.0
    rel_a = np.zeros_like(a_ref)
    for got, ref in ((lin.A, a_ref), (lin.B, b_ref)):
        nz = ref != 0
        rel = np.abs(got - ref) / np.where(nz, np.abs(ref), 1.0)
        worst = max(worst, float(rel[nz].max()))
        zero = max(zero, float(np.abs(got[~nz]).max() / np.abs(ref).max()))
        if got.shape == a_ref.shape:
            rel_a = np.where(nz, rel, 0.0)
    return worst, zero, lin.A, rel_a


worst, zero, A, rel_A = compare_appendix(params, gamma_bar)
print(f"Jacobian vs Appendix 2 at gamma_bar = {list(gamma_bar)}: max relative difference "
      f"{worst:.3g} (non-zero entries), largest entry where the Appendix has 0: "
      f"{zero:.3g} of the largest")

rng = np.random.default_rng(7)
n_random = 5 if args.short else 50
worst_random = 0.0
for _ in range(n_random):
    L = rng.uniform(2.0, 30.0)
    p = PointMassParams(vehicle_mass_kg=rng.uniform(1, 150), payload_mass_kg=rng.uniform(1, 300),
                        cable_length_m=L)
    span, angle = rng.uniform(0.2, 1.8) * L, rng.uniform(0.2, 1.3)
    worst_random = max(worst_random,
                       compare_appendix(p, (span * np.cos(angle), span * np.sin(angle), 0))[0])
print(f"max relative difference over {n_random} random formations and parameters: "
      f"{worst_random:.3g}")
print(f"Jacobian/Appendix agreement: {max(worst, worst_random):.3g}")

# %%
fig, (ax1, ax2) = new_figure(1, 2, figsize=(11, 4.5))
rows = slice(7, 14)
with np.errstate(divide="ignore"):
    im = ax1.imshow(np.log10(np.abs(A[rows])), cmap="viridis")
fig.colorbar(im, ax=ax1, label="log10 |A_ij|")
ax1.set_title("A (rows 8-14): the exact Jacobian")
im2 = ax2.imshow(np.log10(np.maximum(rel_A[rows], 1e-17)), cmap="magma", vmin=-17, vmax=-9)
fig.colorbar(im2, ax=ax2, label="log10 relative difference")
ax2.set_title("|A - A_Appendix 2| / |A_Appendix 2|")
for ax in (ax1, ax2):
    ax.set_xticks(range(14), STATE_NAMES, rotation=90, fontsize=7)
    ax.set_yticks(range(7), [f"d {n}/dt" for n in STATE_NAMES[7:]], fontsize=7)
fig.tight_layout()
save(fig, args.out, "jacobian_vs_appendix.png")

fig, ax = new_figure(figsize=(5.5, 4.5))
m_num = np.array(M.subs(values), dtype=float)
im = ax.imshow(m_num, cmap="coolwarm", vmin=-np.abs(m_num).max(), vmax=np.abs(m_num).max())
fig.colorbar(im, ax=ax, label="M_ij at hover")
ax.set_xticks(range(7), names, rotation=90)
ax.set_yticks(range(7), names)
ax.set_title("mass matrix M at the hover")
fig.tight_layout()
save(fig, args.out, "mass_matrix.png")

# %% [markdown]
# ## LaTeX export
# The same terms for any formation, in the paper's symbols (gamma = r1 - r2, beta, ell,
# common subexpressions w_k); the CLI does the same with `slungload model export`.

# %%
start = time.perf_counter()
files = export_model("latex", args.out / "latex", overwrite=True)
print(f"LaTeX in {time.perf_counter() - start:.1f} s: " + ", ".join(str(f) for f in files))
