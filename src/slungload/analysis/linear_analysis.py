"""Linear analysis of the hover model with python-control.

Systems carry the paper's state and input names (``r1_x`` ... ``zeta_dot``, ``u1_x`` ...
``u2_z``). Observability and controllability are measured as the dimension of the
observable (controllable) subspace, grown by orthonormal Krylov steps
span{C^T, A^T C^T, ...}: unlike the rank of the raw matrix [C; CA; ...; CA^13], it does
not lose accuracy to powers of A.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import control as ct
import numpy as np
import scipy.linalg

from slungload.model.linear import LinearModel, discretize
from slungload.model.pointmass import INPUT_NAMES, STATE_NAMES

__all__ = [
    "MEASUREMENT_SETS",
    "ModeTable",
    "LinearAnalysis",
    "state_space",
    "swing_state_space",
    "measurement_system",
    "poles",
    "mode_table",
    "format_modes",
    "subspace_dimension",
    "observability_rank",
    "controllability_rank",
    "analyse",
    "ControlledSwing",
    "payload_control_modes",
    "cascade_model",
    "plot_payload_control_poles",
]

SWING_STATES = ("zeta", "zeta_dot")
H_SWING = np.array([[1.0, 0.0]])  # Eq. 39

# What the flight computer measures (Sec. 3.1, 4.3): positions of both vehicles and
# vehicle 1's acceleration, and subsets of it.
MEASUREMENT_SETS = {
    "r1, r2, a1 (paper)": ("r1", "r2", "a1"),
    "r1, r2": ("r1", "r2"),
    "a1 only": ("a1",),
}


def state_space(lin: LinearModel) -> ct.StateSpace:
    """The full 14-state model y_dot = A y + B u, outputs = states (deviations from y_bar)."""
    return ct.ss(lin.A, lin.B, np.eye(14), np.zeros((14, 6)), name="pointmass",
                 states=list(STATE_NAMES), inputs=list(INPUT_NAMES),
                 outputs=list(STATE_NAMES))  # fmt: skip


def swing_state_space(lin: LinearModel, discrete: bool = False) -> ct.StateSpace:
    """The swing model (Eqs. 30-32, 39), or its discretisation (Phi, Psi, dt) if ``discrete``."""
    a, b = (lin.Phi, lin.Psi) if discrete else (lin.A_zeta, lin.B_zeta)
    kwargs = {"dt": lin.dt_s} if discrete else {}
    return ct.ss(a, b, H_SWING, np.zeros((1, 6)), name="swing_d" if discrete else "swing",
                 states=list(SWING_STATES), inputs=list(INPUT_NAMES),
                 outputs=["zeta_m"], **kwargs)  # fmt: skip


def measurement_system(lin: LinearModel, measured=("r1", "r2", "a1")) -> ct.StateSpace:
    """Full model whose outputs are the measured quantities: r1, r2 (m), a1 (m/s^2), NED."""
    rows_c, rows_d, names = [], [], []
    for q in measured:
        if q == "r1":
            rows_c.append(np.eye(14)[0:3]), rows_d.append(np.zeros((3, 6)))
        elif q == "r2":
            rows_c.append(np.eye(14)[3:6]), rows_d.append(np.zeros((3, 6)))
        elif q == "a1":
            rows_c.append(lin.A[7:10]), rows_d.append(lin.B[7:10])
        else:
            raise ValueError(f"measured quantity {q!r}: must be one of 'r1', 'r2', 'a1'")
        names += [f"{q}_{ax}" for ax in "xyz"]
    return ct.ss(lin.A, lin.B, np.vstack(rows_c), np.vstack(rows_d), name="measured",
                 states=list(STATE_NAMES), inputs=list(INPUT_NAMES),
                 outputs=names)  # fmt: skip


def poles(lin: LinearModel) -> np.ndarray:
    """Poles of the full model, sorted by imaginary part.

    Without payload drag A = [[0, I], [K, 0]], so the poles are +-sqrt(eig K) exactly; the
    translation modes are defective double zeros that a general eigensolver scatters
    by ~1e-8 (eigenvalues of K below 1e-12 of the largest are the translation zeros,
    set to 0). With drag the general eigensolver is used.
    """
    k, damp_block = lin.A[7:14, 0:7], lin.A[7:14, 7:14]
    if np.all(damp_block == 0):
        ev = np.linalg.eigvals(k)
        ev = np.where(np.abs(ev) < 1e-12 * np.abs(ev).max(), 0.0, ev)  # exact zeros
        s = np.sqrt(ev.astype(complex))
        p = np.concatenate([s, -s])
    else:
        p = np.linalg.eigvals(lin.A)
    return p[np.lexsort((p.real, p.imag))]


@dataclass(frozen=True)
class ModeTable:
    """Poles with natural frequency (rad/s) and damping ratio; zero poles have wn = 0."""

    poles: np.ndarray
    wn_rad_s: np.ndarray
    damping: np.ndarray


def mode_table(p: np.ndarray) -> ModeTable:
    """Natural frequency |s| and damping ratio -Re(s)/|s| (1 for s = 0) of each pole."""
    wn = np.abs(p)
    with np.errstate(invalid="ignore", divide="ignore"):
        damping = np.where(wn > 0, -p.real / np.where(wn > 0, wn, 1.0), 1.0)
    return ModeTable(p, wn, damping)


def _pole_kind(s: complex, scale: float, rtol: float) -> str:
    tol = rtol * max(scale, 1.0)
    if abs(s) <= tol:
        return "zero"
    if abs(s.real) <= tol:
        return "marginal"
    return "stable" if s.real < 0 else "unstable"


def format_modes(modes: ModeTable, title: str = "poles", rtol: float = 1e-6) -> str:
    """The poles as text for a reader: conjugate pairs on one line, repeated zero poles
    counted on one, each line saying what the pole means, then the verdict (stable,
    marginally stable or unstable).

    A pole within ``rtol`` of the largest |s| (at least 1 1/s) of zero counts as zero, a
    real part that small as zero (a general eigensolver scatters a defective double zero
    by about the square root of machine precision, ~1e-8). Zero poles have no natural
    frequency or damping ratio: they are free motions (a position that drifts, nothing
    pulling it back); poles on the imaginary axis are undamped oscillations (damping
    ratio 0).
    """
    p = np.asarray(modes.poles, dtype=complex)
    scale = float(np.abs(p).max()) if p.size else 1.0
    kinds = [_pole_kind(s, scale, rtol) for s in p]
    lines = [f"{title} [1/s] ({p.size}):"]
    n_zero = kinds.count("zero")
    if n_zero:
        lines.append(f"  s = {f'0 (x{n_zero})':<24} free motion: no restoring force, so an "
                     "offset or a constant drift stays until control removes it")
    used = [k == "zero" for k in kinds]
    for i, (s, wn, z, kind) in enumerate(zip(p, modes.wn_rad_s, modes.damping, kinds,
                                             strict=True)):
        if used[i]:
            continue
        used[i] = True
        pair = False
        if abs(s.imag) > rtol * max(scale, 1.0):  # find the conjugate, list the pair once
            for j in range(i + 1, p.size):
                if not used[j] and abs(p[j] - s.conjugate()) <= 1e-9 * max(abs(s), 1.0):
                    used[j] = pair = True
                    break
        re = 0.0 if kind == "marginal" else s.real + 0.0
        im = abs(s.imag) if pair else s.imag + 0.0
        sign = "+-" if pair else ("+" if im >= 0 else "-")
        where = (f"{sign}{abs(im):.5g}j" if kind == "marginal"
                 else f"{re:+.5g} {sign} {abs(im):.5g}j" if im else f"{re:+.5g}")
        if kind == "marginal":
            what = (f"wn {wn:.5g} rad/s, period {2 * np.pi / wn:.4g} s: undamped oscillation "
                    "(damping ratio 0)")
        elif kind == "stable":
            what = f"wn {wn:.5g} rad/s, damping ratio {z:.3g}: decays"
        else:
            what = f"wn {wn:.5g} rad/s: grows (unstable)"
        lines.append(f"  s = {where:<24} {what}")
    if "unstable" in kinds:
        verdict = "unstable: a pole in the right half-plane grows without bound"
    elif "zero" in kinds or "marginal" in kinds:
        verdict = ("marginally stable: no pole in the right half-plane, but poles on the "
                   "imaginary axis, so a disturbance is neither damped out nor amplified "
                   "(swings keep swinging, drifts keep drifting); control adds the damping")
    else:
        verdict = "asymptotically stable: every pole in the left half-plane"
    lines.append(f"  -> {verdict}")
    return "\n".join(lines)


def subspace_dimension(a: np.ndarray, b: np.ndarray, rtol: float = 1e-10) -> int:
    """Dimension of span{b, a b, a^2 b, ...} by orthonormal Krylov steps."""
    n = a.shape[0]
    scale = max(np.linalg.norm(a, 2), 1e-300)
    q = scipy.linalg.orth(b, rcond=rtol)
    while q.shape[1] < n:
        grown = scipy.linalg.orth(np.hstack([q, a @ q / scale]), rcond=rtol)
        if grown.shape[1] == q.shape[1]:
            break
        q = grown
    return q.shape[1]


def observability_rank(a: np.ndarray, c: np.ndarray) -> int:
    """Dimension of the observable subspace of (a, c)."""
    return subspace_dimension(a.T, c.T)


def controllability_rank(a: np.ndarray, b: np.ndarray) -> int:
    """Dimension of the controllable subspace of (a, b)."""
    return subspace_dimension(a, b)


@dataclass(frozen=True)
class LinearAnalysis:
    """What :func:`analyse` finds. Frequencies in rad/s, periods in s."""

    linear: LinearModel
    poles: np.ndarray
    modes: ModeTable
    swing_poles: np.ndarray
    swing_frequency_rad_s: float
    swing_period_s: float
    swing_observability_rank: int
    swing_controllability_rank: int
    full_controllability_rank: int
    full_observability_ranks: dict[str, int] = field(default_factory=dict)
    discrete_swing: ct.StateSpace | None = None


def analyse(lin: LinearModel) -> LinearAnalysis:
    """Poles, damping, swing period, observability and controllability of ``lin``."""
    p = poles(lin)
    full_obs = {
        label: observability_rank(lin.A, measurement_system(lin, q).C)
        for label, q in MEASUREMENT_SETS.items()
    }
    return LinearAnalysis(
        linear=lin,
        poles=p,
        modes=mode_table(p),
        swing_poles=np.linalg.eigvals(lin.A_zeta),
        swing_frequency_rad_s=lin.swing_frequency_rad_s,
        swing_period_s=lin.swing_period_s,
        swing_observability_rank=observability_rank(lin.A_zeta, H_SWING),
        swing_controllability_rank=controllability_rank(lin.A_zeta, lin.B_zeta),
        full_controllability_rank=controllability_rank(lin.A, lin.B),
        full_observability_ranks=full_obs,
        discrete_swing=swing_state_space(lin, discrete=True),
    )


@dataclass(frozen=True)
class ControlledSwing:
    """The swing mode of :func:`cascade_model` (linearised point mass, cascade loops, force
    lag) closed by a payload-control law.

    law : "off" or "pd" (Eq. 47 on the true swing); poles : all closed-loop poles,
    continuous (1/s); swing_pole : the one whose eigenvector moves zeta most; damping,
    frequency_rad_s : of it.
    """

    law: str
    poles: np.ndarray
    swing_pole: complex
    damping: float
    frequency_rad_s: float


def cascade_model(lin: LinearModel, gains=None, tau_xy_s: float = 0.3,
                  tau_z_s: float = 0.05) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """(A, B) discretised at ``lin.dt_s``: the point-mass model ``lin`` in deviation
    coordinates about the cascade's set points, closed by the cascade's outer loops
    (position P, velocity P, velocity derivative on the measurement; ``CascadeGains``, the
    slow velocity integral left out) with the thrust vector following its command through
    a first-order lag (``tau_xy_s``, ``tau_z_s``, s). States (20): y - y_sp (14) and the
    six force deviations over m (m/s^2); input (4): [a_PC,1x, a_PC,1y, a_PC,2x, a_PC,2y],
    the commanded force being m (a_VC + a_PC)."""
    from slungload.control.cascade import CascadeGains

    gains = gains or CascadeGains()
    m = lin.params.vehicle_mass_kg
    e = np.zeros((6, 4))  # a_PC components into [u1; u2] (horizontal only)
    e[0, 0] = e[1, 1] = e[3, 2] = e[4, 3] = 1.0
    kp = np.array([gains.pos_xy_p, gains.pos_xy_p, gains.pos_z_p] * 2)
    kv = np.array([gains.vel_xy_p, gains.vel_xy_p, gains.vel_z_p] * 2)
    kd = np.array([gains.vel_xy_d, gains.vel_xy_d, gains.vel_z_d] * 2)
    kc = np.zeros((6, 14))  # a_VC = Kv (Kp (r_sp - r) + v_sp - v) in deviations
    kc[np.arange(6), np.arange(6)] = -kv * kp
    kc[np.arange(6), 7 + np.arange(6)] = -kv
    sel = np.zeros((6, 14))
    sel[np.arange(6), 7 + np.arange(6)] = 1.0  # vehicle accelerations = S y_dot
    tinv = np.diag(1.0 / np.array([tau_xy_s, tau_xy_s, tau_z_s] * 2))
    dk = np.diag(kd)
    bm = m * lin.B  # the force states are held as accelerations, f / m (m/s^2)
    a_c = np.zeros((20, 20))
    a_c[:14, :14] = lin.A
    a_c[:14, 14:] = bm
    # f_cmd / m = Kc y - Kd S (A y + B f) + E a_PC;  f_dot = (f_cmd - f) / tau
    a_c[14:, :14] = tinv @ (kc - dk @ sel @ lin.A)
    a_c[14:, 14:] = tinv @ (-dk @ sel @ bm - np.eye(6))
    b_c = np.zeros((20, 4))
    b_c[14:] = tinv @ e
    return discretize(a_c, b_c, lin.dt_s)


def payload_control_modes(lin: LinearModel, k_p: float = 9.0, k_d: float = 2.0,
                          gains=None) -> list[ControlledSwing]:  # fmt: skip
    """Closed-loop poles of :func:`cascade_model` under no payload control and the PD law
    of Eq. 47, and the damping each gives the swing mode."""
    a, b = cascade_model(lin, gains)
    n = a.shape[0]
    k_pd = np.zeros((b.shape[1], n))
    x_h = lin.x_h_bar
    for agent in (0, 1):  # inputs: [a1_x, a1_y, a2_x, a2_y]
        for axis in (0, 1):
            k_pd[2 * agent + axis, 6] = k_p * x_h[axis]
            k_pd[2 * agent + axis, 13] = k_d * x_h[axis]
    out = []
    for law, closed in (("off", a), ("pd", a + b @ k_pd)):
        z, vecs = np.linalg.eig(closed)
        s = np.log(z.astype(complex)) / lin.dt_s
        share = np.abs(vecs[6]) / np.linalg.norm(vecs, axis=0)
        share[np.abs(s.imag) < 1e-6] = 0.0  # the swing oscillates
        k = int(np.argmax(share))
        pole = complex(s[k].real, abs(s[k].imag))
        out.append(ControlledSwing(law, s, pole, float(-pole.real / abs(pole)), abs(pole)))
    return out


def plot_payload_control_poles(modes: list[ControlledSwing], path) -> None:
    """Pole plot (continuous s-plane, the slow region) of :func:`payload_control_modes`."""
    from slungload.analysis.plots import new_figure

    fig, ax = new_figure(figsize=(7, 5))
    for m, marker in zip(modes, ("o", "x", "+"), strict=False):
        slow = m.poles[np.abs(m.poles) < 3.0]
        ax.scatter(slow.real, slow.imag, marker=marker, label=f"{m.law} (swing damping "
                   f"{m.damping:.3f})")  # fmt: skip
        ax.annotate(m.law, (m.swing_pole.real, m.swing_pole.imag), fontsize=8)
    ax.axvline(0, color="k", lw=0.5)
    ax.set_xlabel("Re s (1/s)")
    ax.set_ylabel("Im s (rad/s)")
    ax.set_title("Closed-loop poles of the linear model with the cascade: no PC, PD (Eq. 47)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
