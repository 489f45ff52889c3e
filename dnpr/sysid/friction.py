"""Friction (and mass) identification: population start, then Gauss-Newton.

Search: a population of frictions, log-spaced over ``friction_range``, is simulated in one
vmapped call (the loss over mu has local minima and, at the 1% scale, jumps: the box's
slip and rocking switch between regimes), then Gauss-Newton from the best candidates.
Measured (synthetic, 1 mm noise, 60 Hz, box 10x10x5 cm, 16 envs, 2 starts, 4 iterations,
this 2-core CPU, ~25 s each): over 5 noise draws the errors were -3.8..+0.2% at mu 0.15,
-6.3..+0.3% at 0.45 and -0.0..+1.1% at 0.9. Smoothed against AD, on the same three
observations (earlier versions of both searches): the smoothed Jacobian (antithetic
pairs in one population-sized batch, ``smoothed_gauss_newton``) gave -1.2 / -2.2 / +0.2%,
reusing the population's compiled program; the forward-mode AD Jacobian (``jax.jacfwd``;
reverse mode fails through MJX's solver while-loop) gave -3.5 / -2.0 / +5.4% after a
further ~45 s compile: the raw derivative is exact but local, it jumps with the regime
switches (its Gauss-Newton steps were often rejected). So smoothing is the default, AD
an option (``method="ad"``).

Mass: Coulomb sliding does not depend on it, MuJoCo's contact softness is scaled by it
(``apply_params``: the contact behaves alike for every box) and the arm feels it only as a
small load. What is left in MJX is weak and irregular: at the true friction, noise-free,
the loss moves by < 0.2 (the 1 mm noise floor is ~1) within +-15% of the mass, but jumps
by 2-800x at some masses (regime switches). Measured: fitting the mass gave +25% and
+210% errors and pulled the friction 4-20% off; a mass guess 20% low shifted the friction
by -14% (mu 0.15), +3% (0.45) and -5% (0.9) (earlier versions of the search). So: weigh
the box; the mass is fit only on request (``fit_mass``), and every fit reports its loss
profile over mass.
"""

from __future__ import annotations

import dataclasses
import time

import jax
import jax.numpy as jnp
import numpy as np

from dnpr.config import EnvConfig
from dnpr.robot.objects import ObjectModel
from dnpr.sysid.box_fit import (FRICTION_RANGE, compiled_programs, motion_arrays, check_motion,
                                make_problem, population_losses, residuals, simulate_boxes)


def levenberg_marquardt(cfg, prob, base, motion, theta0, fit_mass, iterations=6,
                        bounds=((np.log(0.02), np.log(3.0)), (np.log(0.01), np.log(5.0)))):
    """LM on (log friction, log mass) with the forward-mode Jacobian -> (theta, loss, J, r).

    Without ``fit_mass`` only the friction moves (theta0's mass stays); J [M, 2] always
    holds both columns.
    """
    jac = compiled_programs(cfg)["jac"]
    arrays = motion_arrays(motion)

    def evaluate(th):
        J, r = jac(jnp.asarray(th, jnp.float32), base, prob, *arrays)
        return np.asarray(J, np.float64).reshape(-1, 2), np.asarray(r, np.float64).ravel()

    free = [0, 1] if fit_mass else [0]
    lo, hi = np.array(bounds).T
    theta = np.asarray(theta0, np.float64)
    J, r = evaluate(theta)
    loss, lam = float(np.mean(r**2)), 1e-3
    n = len(free)
    for _ in range(iterations):
        Jf = J[:, free]
        A, g = Jf.T @ Jf, Jf.T @ r
        delta = np.zeros(2)
        delta[free] = -np.linalg.solve(A + lam * np.diag(np.diag(A)) + 1e-9 * np.eye(n), g)
        cand = np.clip(theta + np.clip(delta, -0.3, 0.3), lo, hi)
        J2, r2 = evaluate(cand)
        loss2 = float(np.mean(r2**2)) if np.all(np.isfinite(r2)) else np.inf
        if loss2 < loss:
            theta, J, r, loss, lam = cand, J2, r2, loss2, lam / 3
            if np.abs(delta).max() < 1e-3:
                break
        else:
            lam *= 10
    return theta, loss, J, r


def smoothed_gauss_newton(cfg, prob, base, motion, theta0, fit_mass, iterations=4,
                          population=16, scale=((0.08, 0.2), (0.02, 0.05)),
                          bounds=((np.log(0.02), np.log(3.0)), (np.log(0.01), np.log(5.0)))):
    """Gauss-Newton with a smoothed Jacobian -> (theta, loss, J [M, 2], r [M]).

    Each iteration is one population-sized batch: the centre and k = (population - 1) // 2
    antithetic pairs theta +- u_k (along log friction; with ``fit_mass`` spread over
    directions in (log friction, log mass)), of sizes spread up to 1.75 x the smoothing
    scale, which shrinks geometrically from scale[0] to scale[1] (per parameter) over the
    iterations: coarse first (across the population's grid spacing), fine last. The
    Jacobian is the least-squares slope of the pairs' residual differences (a smoothed
    derivative: it averages over the regime switches that make the raw one jump). Every
    evaluated point is a candidate; the Gauss-Newton step starts from the best seen.
    """
    k = (population - 1) // 2
    mags = np.linspace(0.25, 1.75, k)
    if fit_mass:
        ang = np.pi * (np.arange(k) + 0.5) / k
        dirs = np.stack([np.cos(ang), np.sin(ang)], 1)
    else:
        dirs = np.tile([1.0, 0.0], (k, 1))
    free = [0, 1] if fit_mass else [0]
    lo, hi = np.array(bounds).T
    s_hi, s_lo = (np.asarray(x, np.float64) for x in scale)
    batched_residuals = jax.vmap(lambda yy: residuals(prob, yy))

    def batch(th, u):
        pts = np.clip(np.concatenate([th[None], th + u, th - u]), lo, hi)
        y = simulate_boxes(cfg, base, motion, np.exp(pts[:, 0]), np.exp(pts[:, 1]), population)
        r = np.asarray(batched_residuals(jnp.asarray(y)), np.float64).reshape(len(y), -1)
        loss = np.where(np.all(np.isfinite(r), 1), np.mean(r**2, 1), np.inf)
        diff = 0.5 * (r[1:k + 1] - r[k + 1:])
        J = np.linalg.lstsq(pts[1:k + 1] - th, np.nan_to_num(diff), rcond=None)[0].T  # [M, 2]
        return pts, r, loss, J

    theta = np.clip(np.asarray(theta0, np.float64), lo, hi)
    best_loss, best_theta, best_r, lam = np.inf, theta, None, 1e-3
    for it in range(iterations):
        frac = it / (iterations - 1) if iterations > 1 else 1.0
        u = dirs * mags[:, None] * (s_hi * (s_lo / s_hi) ** frac)
        pts, r, loss, J = batch(theta, u)
        i = int(np.argmin(loss))
        if loss[i] < best_loss:
            best_loss, best_theta, best_r, lam = float(loss[i]), pts[i], r[i], lam / 3
        else:
            lam *= 10
        Jf = J[:, free]
        A, g = Jf.T @ Jf, Jf.T @ best_r
        delta = np.zeros(2)
        delta[free] = -np.linalg.solve(A + lam * np.diag(np.diag(A)) + 1e-9 * np.eye(len(free)), g)
        theta = np.clip(best_theta + np.clip(delta, -0.3, 0.3), lo, hi)
    return best_theta, best_loss, J, best_r


@dataclasses.dataclass
class ObjectFit:
    """friction (and mass: the guess unless fit); rms_mm: RMS distance of the simulated from
    the observed box centre [mm]; loss: mean squared normalized residual (~1 when the fit
    is as good as the noise); population: (friction, loss) of the first batch;
    mass_profile: (mass, loss) at the fitted friction for masses from half to twice the
    result (flat: the mass is not observable; see ``identify_object``); starts: (start
    friction, end friction, loss) of each Gauss-Newton run; seconds per stage."""

    friction: float
    mass: float
    mass_fit: bool
    rms_mm: float
    loss: float
    population: list
    mass_profile: list
    starts: list
    seconds: dict

    def summary(self) -> str:
        m = f"mass {self.mass:.3f} kg" + ("" if self.mass_fit else " (the guess, not fit)")
        prof = " ".join(f"{m_:.3g}:{l_:.3g}" for m_, l_ in self.mass_profile)
        prof = f"loss vs mass [kg] {prof}; " if prof else ""
        return (f"friction {self.friction:.3f}, {m}; box centre RMS residual {self.rms_mm:.2f} mm "
                f"(loss {self.loss:.3g}); {prof}"
                + ", ".join(f"{k} {v:.1f} s" for k, v in self.seconds.items()))


def identify_object(observed, plan, object_guess: ObjectModel, fit_mass: bool = False,
                    population: int = 16, starts: int = 2, iterations: int = 4,
                    noise: float = 1e-3, friction_range=FRICTION_RANGE,
                    method: str = "smoothed", profile_mass: bool = True,
                    cfg: EnvConfig | None = None, progress=None) -> ObjectFit:
    """Friction (and mass) of the box whose trajectory ``observed`` (a BoxObservation) was
    recorded under the tray motion ``plan`` (a Motion or Plan from rest at home).

    ``object_guess``: size (must be right) and mass/restitution guesses. ``noise`` [m]: the
    observation noise the residuals are scaled by. ``population`` frictions log-spaced over
    ``friction_range``; then, from the ``starts`` best of them, ``iterations`` of
    Gauss-Newton with the smoothed Jacobian (``method="smoothed"``, one population-sized
    batch per iteration, no further compile) or Levenberg-Marquardt with the forward-mode
    AD Jacobian (``method="ad"``). ``profile_mass``: also report the loss over mass (one
    more batch).
    """
    if method not in ("smoothed", "ad"):
        raise ValueError(f"method must be 'smoothed' or 'ad', got {method!r}")
    cfg = cfg or EnvConfig()
    check_motion(plan, cfg)
    prob, base = make_problem(observed, plan, object_guess, cfg, noise)
    t0 = time.perf_counter()
    grid = np.geomspace(*friction_range, population)
    losses = population_losses(cfg, prob, base, plan, grid)
    if progress:
        progress("population: " + " ".join(f"{m:.2f}:{v:.3g}" for m, v in zip(grid, losses)))
    t1 = time.perf_counter()
    runs = []
    for i in np.argsort(losses)[:starts]:
        th0 = [np.log(grid[i]), np.log(object_guess.mass)]
        if method == "ad":
            theta, loss, J, r = levenberg_marquardt(cfg, prob, base, plan, th0, fit_mass,
                                                    iterations)
        else:
            theta, loss, J, r = smoothed_gauss_newton(cfg, prob, base, plan, np.array(th0),
                                                      fit_mass, iterations, population)
        runs.append((float(grid[i]), theta, loss, J, r))
        if progress:
            progress(f"{method} Gauss-Newton from friction {grid[i]:.3f}: "
                     f"friction {np.exp(theta[0]):.4f}"
                     + (f", mass {np.exp(theta[1]):.4f} kg" if fit_mass else "")
                     + f", loss {loss:.4g}")
    _, theta, loss, J, r = min(runs, key=lambda run: run[2])
    t2 = time.perf_counter()
    masses = np.exp(theta[1]) * np.geomspace(0.5, 2.0, min(population, 9))
    profile = (population_losses(cfg, prob, base, plan, np.full(masses.size, np.exp(theta[0])),
                                 masses, pad_to=population) if profile_mass else np.full(0, np.nan))
    masses = masses[:profile.size]
    rms_mm = 1e3 * noise * float(np.sqrt(np.mean(np.sum(r.reshape(-1, 12)[:, :3] ** 2, -1))))
    return ObjectFit(
        friction=float(np.exp(theta[0])), mass=float(np.exp(theta[1])), mass_fit=fit_mass,
        rms_mm=rms_mm, loss=float(loss), population=list(zip(grid.tolist(), losses.tolist())),
        mass_profile=list(zip(masses.tolist(), profile.tolist())),
        starts=[(s, float(np.exp(th[0])), lo) for s, th, lo, _, _ in runs],
        seconds={"population": t1 - t0, "refine": t2 - t1,
                 "mass profile": time.perf_counter() - t2},
    )


