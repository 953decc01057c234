"""The Dormand-Prince 8(5,3) integrator of the followed path: DOP853 (Hairer, Norsett &
Wanner, *Solving Ordinary Differential Equations I*, 2nd ed., II.5 and II.6; their Fortran
``dop853``), numpy only.

The kinematic systems' followed path (:func:`controls.follow.follow`: xdot = F_f(x) u, eq. 1,
integrated from the start) was scipy's ``solve_ivp(method="DOP853", t_eval=t)``.  This is the
same method, step for step (the package's docstring says why):

* the twelve stages of the 8th-order formula and its two embedded estimates, of orders 5 and
  3, combined into one error measure (II.10: err = h |e5|^2 / sqrt((|e5|^2 + 0.01 |e3|^2) n),
  both in units of atol + rtol max(|y|, |y_new|));
* the step-size rule h <- h min(10, 0.9 err^(-1/8)) after an accepted step (at most 1 after a
  rejection), h <- h max(0.2, 0.9 err^(-1/8)) after a rejected one, steps no shorter than 10
  ulps of t;
* the first step from the start's derivatives (:func:`start.first_step`);
* the 7th-order dense output of three more stages (II.6), evaluated at the requested times in
  each step they fall in.

Its numbers are scipy's to the bit (tested on linear, nonlinear and stiffish systems).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from motionsketch_cli.integrators.start import RTOL_FLOOR, first_step

#: Step-size control: safety factor, and the most a step may shrink and grow by.
SAFETY, MIN_FACTOR, MAX_FACTOR = 0.9, 0.2, 10.0
#: The error estimator's order (the exponent of the step rule is -1 / (ORDER + 1)).
ORDER = 7

# The Butcher tableau of DOP853 (Hairer's coefficients): the nodes C of the 12 stages and the
# 3 stages of the dense output (C[12] = 1 is the end point's derivative), the rows of A below
# the diagonal, the weights B, the embedded estimates E3 and E5 (over the 12 stages and the end
# point's derivative) and the dense output's D (over all 16).
C = np.array([
    0.0, 0.05260015195876773, 0.0789002279381516, 0.1183503419072274, 0.2816496580927726,
    0.3333333333333333, 0.25, 0.3076923076923077, 0.6512820512820513, 0.6, 0.8571428571428571,
    1.0, 1.0, 0.1, 0.2, 0.7777777777777778])
A = (
    (0.05260015195876773,),
    (0.0197250569845379, 0.0591751709536137),
    (0.02958758547680685, 0.0, 0.08876275643042054),
    (0.2413651341592667, 0.0, -0.8845494793282861, 0.924834003261792),
    (0.037037037037037035, 0.0, 0.0, 0.17082860872947386, 0.12546768756682242),
    (0.037109375, 0.0, 0.0, 0.17025221101954405, 0.06021653898045596, -0.017578125),
    (0.03709200011850479, 0.0, 0.0, 0.17038392571223998, 0.10726203044637328,
     -0.015319437748624402, 0.008273789163814023),
    (0.6241109587160757, 0.0, 0.0, -3.3608926294469414, -0.868219346841726, 27.59209969944671,
     20.154067550477894, -43.48988418106996),
    (0.47766253643826434, 0.0, 0.0, -2.4881146199716677, -0.590290826836843,
     21.230051448181193, 15.279233632882423, -33.28821096898486, -0.020331201708508627),
    (-0.9371424300859873, 0.0, 0.0, 5.186372428844064, 1.0914373489967295, -8.149787010746927,
     -18.52006565999696, 22.739487099350505, 2.4936055526796523, -3.0467644718982196),
    (2.273310147516538, 0.0, 0.0, -10.53449546673725, -2.0008720582248625, -17.9589318631188,
     27.94888452941996, -2.8589982771350235, -8.87285693353063, 12.360567175794303,
     0.6433927460157636),
)
A_EXTRA = (
    (0.056167502283047954, 0.0, 0.0, 0.0, 0.0, 0.0, 0.25350021021662483, -0.2462390374708025,
     -0.12419142326381637, 0.15329179827876568, 0.00820105229563469, 0.007567897660545699,
     -0.008298),
    (0.03183464816350214, 0.0, 0.0, 0.0, 0.0, 0.028300909672366776, 0.053541988307438566,
     -0.05492374857139099, 0.0, 0.0, -0.00010834732869724932, 0.0003825710908356584,
     -0.00034046500868740456, 0.1413124436746325),
    (-0.42889630158379194, 0.0, 0.0, 0.0, 0.0, -4.697621415361164, 7.683421196062599,
     4.06898981839711, 0.3567271874552811, 0.0, 0.0, 0.0, -0.0013990241651590145,
     2.9475147891527724, -9.15095847217987),
)
B = np.array([
    0.054293734116568765, 0.0, 0.0, 0.0, 0.0, 4.450312892752409, 1.8915178993145003,
    -5.801203960010585, 0.3111643669578199, -0.1521609496625161, 0.20136540080403034,
    0.04471061572777259])
E3 = np.array([
    -0.18980075407240762, 0.0, 0.0, 0.0, 0.0, 4.450312892752409, 1.8915178993145003,
    -5.801203960010585, -0.4226823213237919, -0.1521609496625161, 0.20136540080403034,
    0.02265179219836082, 0.0])
E5 = np.array([
    0.01312004499419488, 0.0, 0.0, 0.0, 0.0, -1.2251564463762044, -0.4957589496572502,
    1.6643771824549864, -0.35032884874997366, 0.3341791187130175, 0.08192320648511571,
    -0.022355307863886294, 0.0])
D = np.array([
    [-8.428938276109013, 0.0, 0.0, 0.0, 0.0, 0.5667149535193777, -3.0689499459498917,
     2.38466765651207, 2.117034582445028, -0.871391583777973, 2.2404374302607883,
     0.6315787787694688, -0.08899033645133331, 18.148505520854727, -9.194632392478356,
     -4.436036387594894],
    [10.427508642579134, 0.0, 0.0, 0.0, 0.0, 242.28349177525817, 165.20045171727028,
     -374.5467547226902, -22.113666853125306, 7.733432668472264, -30.674084731089398,
     -9.332130526430229, 15.697238121770845, -31.139403219565178, -9.35292435884448,
     35.81684148639408],
    [19.985053242002433, 0.0, 0.0, 0.0, 0.0, -387.0373087493518, -189.17813819516758,
     527.8081592054236, -11.57390253995963, 6.8812326946963, -1.0006050966910838,
     0.7777137798053443, -2.778205752353508, -60.19669523126412, 84.32040550667716,
     11.99229113618279],
    [-25.69393346270375, 0.0, 0.0, 0.0, 0.0, -154.18974869023643, -231.5293791760455,
     357.6391179106141, 93.40532418362432, -37.45832313645163, 104.0996495089623,
     29.8402934266605, -43.53345659001114, 96.32455395918828, -39.17726167561544,
     -149.72683625798564],
])

STAGES = len(B)  # 12
_A = tuple(np.array(row) for row in A)
_A_EXTRA = tuple(np.array(row) for row in A_EXTRA)


@dataclass(frozen=True)
class Integration:
    """The path at the requested times.

    Attributes
    ----------
    y : ndarray, shape (len(t_eval), n)
        The states at the times reached (fewer rows where the integration failed).
    success : bool
        Whether it reached the end of the interval.
    message : str
    nfev : int
        Evaluations of the right-hand side.
    """

    y: np.ndarray
    success: bool
    message: str
    nfev: int


def _error_norm(K: np.ndarray, h: float, scale: np.ndarray) -> float:
    """The step's error in units of ``scale`` from the stages K (13, n) (the module
    docstring)."""
    err5 = np.dot(K.T, E5) / scale
    err3 = np.dot(K.T, E3) / scale
    e5, e3 = np.linalg.norm(err5) ** 2, np.linalg.norm(err3) ** 2
    if e5 == 0 and e3 == 0:
        return 0.0
    return float(np.abs(h) * e5 / np.sqrt((e5 + 0.01 * e3) * len(scale)))


def _dense(fun: Callable[[float, np.ndarray], np.ndarray], K: np.ndarray, t_old: float,
           h: float, y_old: np.ndarray, y: np.ndarray, f: np.ndarray, times: np.ndarray
           ) -> np.ndarray:
    """The dense output of the step from (t_old, y_old) to y over h at ``times`` (in it),
    shape (len(times), n): the three extra stages into K (16, n), then the interpolant's
    Horner scheme in x and 1 - x."""
    for s, (a, c) in enumerate(zip(_A_EXTRA, C[STAGES + 1:], strict=True), start=STAGES + 1):
        K[s] = fun(t_old + c * h, y_old + np.dot(K[:s].T, a) * h)
    delta = y - y_old
    F = np.empty((7, len(y)))
    F[0] = delta
    F[1] = h * K[0] - delta
    F[2] = 2 * delta - h * (f + K[0])
    F[3:] = h * np.dot(D, K)
    x = ((times - t_old) / h)[:, None]
    out = np.zeros((len(times), len(y)))
    for i, row in enumerate(F[::-1]):
        out += row
        out *= x if i % 2 == 0 else 1 - x
    return out + y_old


def dop853(fun: Callable[[float, np.ndarray], np.ndarray], t_eval: np.ndarray,
           y0: np.ndarray, *, rtol: float = 1e-10, atol: float = 1e-12) -> Integration:
    """Integrate ydot = fun(t, y) from y0 at t_eval[0] to t_eval[-1] (ascending), the path at
    every time of ``t_eval``; ``rtol`` below :data:`RTOL_FLOOR` is raised to it.  Exceptions
    of ``fun`` pass through."""
    t_eval = np.asarray(t_eval, dtype=float)
    t, t_bound = float(t_eval[0]), float(t_eval[-1])
    y = np.asarray(y0, dtype=float)
    rtol = max(rtol, RTOL_FLOOR)
    nfev = 0

    def f_of(s: float, x: np.ndarray) -> np.ndarray:
        nonlocal nfev
        nfev += 1
        return np.asarray(fun(s, x), dtype=float)

    n = len(y)
    K = np.empty((STAGES + 4, n))  # the 12 stages, the end point's f, the dense output's 3
    steps = K[: STAGES + 1]
    f = f_of(t, y)
    h_abs = first_step(f_of, t, y, f, t_bound, ORDER, rtol, atol)
    exponent = -1 / (ORDER + 1)
    out, done = [], 0
    while t < t_bound and n:
        min_step = 10 * np.abs(np.nextafter(t, np.inf) - t)
        h_abs = max(h_abs, min_step)
        rejected = False
        while True:
            if h_abs < min_step:
                return Integration(_rows(out, n), False,
                                   "Required step size is less than spacing between numbers.",
                                   nfev)
            t_new = min(t + h_abs, t_bound)
            h = t_new - t
            h_abs = np.abs(h)
            steps[0] = f
            for s, (a, c) in enumerate(zip(_A, C[1:STAGES], strict=True), start=1):
                steps[s] = f_of(t + c * h, y + np.dot(steps[:s].T, a) * h)
            y_new = y + h * np.dot(steps[:-1].T, B)
            f_new = f_of(t + h, y_new)
            steps[-1] = f_new
            scale = atol + np.maximum(np.abs(y), np.abs(y_new)) * rtol
            error = _error_norm(steps, h, scale)
            if error < 1:
                factor = MAX_FACTOR if error == 0 else min(MAX_FACTOR, SAFETY * error**exponent)
                h_abs *= min(1, factor) if rejected else factor
                break
            h_abs *= max(MIN_FACTOR, SAFETY * error**exponent)
            rejected = True
        upto = int(np.searchsorted(t_eval, t_new, side="right"))
        if upto > done:
            out.append(_dense(f_of, K, t, h, y, y_new, f_new, t_eval[done:upto]))
            done = upto
        t, y, f = t_new, y_new, f_new
    if n == 0:
        out.append(np.zeros((len(t_eval), 0)))
    return Integration(_rows(out, n), True,
                       "The solver successfully reached the end of the integration interval.",
                       nfev)


def _rows(parts: list[np.ndarray], n: int) -> np.ndarray:
    """The dense outputs' rows stacked, (0, n) where there are none."""
    return np.concatenate(parts) if parts else np.zeros((0, n))
