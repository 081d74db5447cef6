"""Several experiments at once (issue 28): which experiment to run next, and what each one
tells about each parameter (pure: a fitted Stage in, numbers out).

Everything here works on a **linearised posterior** (a Fisher-information proxy) in the
prior's unit cube, at a set of posterior draws theta_s:

    I_e(theta) = J_e(theta)^T Sigma_e(theta)^-1 J_e(theta),
    Sigma_e(theta) = diag(sigma^2) + S_e + diag(v_e(theta)),
    V = (mean_s sum_e I_e(theta_s) + 12 Id)^-1,

J_e the surrogates' mean gradient of experiment e's components (central differences),
S_e its pooled seed covariance, v_e the surrogates' variance, 12 Id the precision of the
uniform prior on [0, 1] (variance 1/12). V approximates the posterior covariance; the
"widest normalised interval" is the parameter j* whose actual 95 % interval (from the
stage's posterior, unit cube) is widest.

- **Design** (`pick_points`): a new point x of experiment e, run at its seeds_per_point
  seeds, lowers the variance of e's surrogates at every draw by the Gaussian-process
  update v'(theta) = v(theta) - c(theta, x)^2 / (v(x) + S_cc / n) (the GP's posterior
  covariance c; exact for a GP, whatever the run gives). The score of (e, x) is the
  reduction of V_{j* j*} it gives, per expected CPU-second of its runs (n x the mean
  measured wall time of e's runs). A round picks its points greedily, each pick's
  variance update applied before the next. Where no candidate reduces V_{j* j*} (no
  experiment's surrogate limits it), the score falls back to the mean reduction of the
  surrogate variance over the noise variance at the draws, per CPU-second.
- **Exploration** (`pick_points`, first): the score above can keep choosing a cheap
  experiment while another one's surrogate is still guessing where the posterior lies (its
  variance there well above its noise), and the posterior then rests on that guess. So
  each round first gives one point to every experiment whose surrogate variance, averaged
  over the draws and its components, exceeds EXPLORE_RATIO times its noise variance
  (measurement sigma^2 + seed scatter), at the candidate that most reduces it; the greedy
  score picks the rest. It looks only where the posterior is: a surrogate confidently
  wrong in a corner the posterior has left is not seen (docs/calibration.md, "The misses,
  with the design's exploration rule").
- **Sensitivity** (`sensitivity`): sqrt(diag(J_e^T Sigma_e^-1 J_e)) at the estimate: how
  many noise standard deviations the experiment's observables move across a parameter's
  prior range.
- **Shrink alone** (`shrink_alone`): 1 - sqrt(V^(e)_jj) / sqrt(1/12), V^(e) from
  experiment e's information alone.
- **Next measurement** (`next_measurement`): the experiment whose repeat in the lab (one
  more realisation: its information added once more) shrinks the width of the widest
  interval (sqrt(V_{j* j*})) most, per CPU-second of one of its runs.
"""

from __future__ import annotations

import numpy as np

EVAL_DRAWS = 48
CANDIDATES = 48
PRIOR_PRECISION = 12.0
STEP = 1e-3
#: an experiment whose surrogate variance at the posterior draws, over its noise variance,
#: exceeds this (its surrogate's sd twice the noise's) gets a point of its own in the round
#: (module docstring, "Exploration"); after a first round of four points a smooth model's
#: surrogate sits near 1
EXPLORE_RATIO = 4.0

NEXT_METHOD = ("linearised (Fisher-information) posterior at 48 posterior draws: one more measurement of each "
               "experiment (a lab repeat, its information added once more) against the width of the widest "
               "normalised 95 % interval, per mean CPU-second of one of its runs; the experiments' own kinds only "
               "(runout.calibration.joint)")


def _gradients(stage, u: np.ndarray) -> np.ndarray:
    """(points, components, d) central-difference gradients of the surrogates' means."""
    n, d = u.shape
    lo = np.clip(u - STEP, 0.0, 1.0)
    hi = np.clip(u + STEP, 0.0, 1.0)
    grads = []
    for j in range(d):
        a, b = u.copy(), u.copy()
        a[:, j], b[:, j] = lo[:, j], hi[:, j]
        ma, _ = stage.predict(a)
        mb, _ = stage.predict(b)
        grads.append((mb - ma) / np.maximum(hi[:, j] - lo[:, j], 1e-12)[:, None])
    return np.stack(grads, axis=2)




def _information(J: np.ndarray, fixed: np.ndarray, var: np.ndarray) -> np.ndarray:
    """mean over draws of J^T (fixed + diag(var))^-1 J; J (..., draws, m, d), var (..., draws, m)."""
    m = fixed.shape[0]
    cov = fixed + var[..., :, None] * np.eye(m)
    x = np.linalg.solve(cov, J)
    return np.mean(np.einsum("...smd,...sme->...sde", J, x), axis=-3)


def _widest(stage) -> int:
    q = stage.quantiles_u([0.025, 0.975])
    return int(np.argmax(q[:, 1] - q[:, 0]))


class _Setup:
    """The draws, candidates, gradients and surrogate covariances a decision needs."""

    def __init__(self, stage, n_eval: int = EVAL_DRAWS, n_cand: int = CANDIDATES):
        self.stage = stage
        samples = stage.samples_u
        self.draws = samples[:n_eval]
        self.cand = samples[n_eval:n_eval + n_cand] if len(samples) > n_eval else samples[:n_cand]
        self.J = _gradients(stage, self.draws)  # (draws, comps, d)
        both = np.vstack([self.draws, self.cand])
        self.cov = []  # per component: (draws + candidates)^2 in the observable's units^2
        for j, s in enumerate(stage.surrogates):
            if s.gp is None:
                _, var = s.predict(both)
                self.cov.append(np.diag(var))
            else:
                _, c = s.gp.predict(both, return_cov=True)
                self.cov.append(c * s.scale ** 2)
        self.n_eval = len(self.draws)

    def var_at_draws(self, j: int) -> np.ndarray:
        return np.maximum(np.diag(self.cov[j])[:self.n_eval], 0.0)

    def info(self, e: int) -> np.ndarray:
        idx = self.stage.blocks[e]
        if idx.size == 0:
            return np.zeros((self.stage.d, self.stage.d))
        var = np.stack([self.var_at_draws(j) for j in idx], axis=1)
        return _information(self.J[:, idx, :], self.stage.measured_cov(idx), var)

    def reductions(self, e: int, seeds: int) -> np.ndarray:
        """(candidates, draws, m_e): the variance reduction of e's surrogates at the draws
        from a point at each candidate run at `seeds` seeds."""
        idx = self.stage.blocks[e]
        out = []
        for j in idx:
            c = self.cov[j]
            noise = self.stage.seed_cov[j, j] / max(seeds, 1)
            cross = c[self.n_eval:, :self.n_eval]  # (candidates, draws)
            at = np.maximum(np.diag(c)[self.n_eval:], 0.0) + noise
            out.append(cross ** 2 / np.maximum(at, 1e-300)[:, None])
        return np.stack(out, axis=2) if out else np.zeros((len(self.cand), self.n_eval, 0))

    def update(self, e: int, k: int, seeds: int) -> None:
        """The GP update of e's surrogates after a point at candidate k (exact in the variance)."""
        for j in self.stage.blocks[e]:
            c = self.cov[j]
            noise = self.stage.seed_cov[j, j] / max(seeds, 1)
            col = c[:, self.n_eval + k].copy()
            self.cov[j] = c - np.outer(col, col) / max(col[self.n_eval + k] + noise, 1e-300)


def experiment_costs(spec, runs: list[dict]) -> list[float | None]:
    """Mean measured wall time of each experiment's runs, s (None where none is known)."""
    from .space import experiment_of

    out = []
    for e in spec.experiment_list():
        walls = [float(r["wall_time_s"]) for r in runs if experiment_of(r) == e.index
                 and r.get("wall_time_s") is not None]
        out.append(float(np.mean(walls)) if walls else None)
    return out


def cost_per_run(costs: list[float | None]) -> list[float]:
    """Each experiment's cost per run for the design: its mean wall time, the mean of the
    others' where it has none, 1 s each where none is known."""
    known = [c for c in costs if c is not None and c > 0]
    fill = float(np.mean(known)) if known else 1.0
    return [c if c is not None and c > 0 else fill for c in costs]


def pick_points(stage, seeds: list[int], costs: list[float], n_points: int, runs_left: int,
                cpu_left: float) -> list[tuple[int, np.ndarray]]:
    """Up to n_points (experiment, unit-cube point) picks (see the module docstring); each
    fits in the runs and CPU-seconds left."""
    setup = _Setup(stage)
    n_exp = len(stage.blocks)
    widest = _widest(stage)
    prior = PRIOR_PRECISION * np.eye(stage.d)
    picks = []

    def take(e: int, k: int) -> None:
        nonlocal runs_left, cpu_left
        picks.append((e, setup.cand[k].copy()))
        setup.update(e, k, seeds[e])
        runs_left -= seeds[e]
        cpu_left -= seeds[e] * costs[e]

    for e in range(n_exp):  # exploration: a surrogate still guessing where the posterior lies
        if len(picks) >= n_points or stage.blocks[e].size == 0 or seeds[e] > runs_left \
                or seeds[e] * costs[e] > cpu_left or surrogate_noise_ratio(setup, e) <= EXPLORE_RATIO:
            continue
        take(e, int(np.argmax(_plain_reduction(setup, e, seeds[e]))))
    for _ in range(n_points - len(picks)):
        infos = [setup.info(e) for e in range(n_exp)]
        total = sum(infos) + prior
        base = np.linalg.inv(total)[widest, widest]
        best, best_score, fallback, fallback_score = None, 0.0, None, -1.0
        for e in range(n_exp):
            cost = seeds[e] * costs[e]
            if seeds[e] > runs_left or cost > cpu_left or stage.blocks[e].size == 0:
                continue
            idx = stage.blocks[e]
            var = np.stack([setup.var_at_draws(j) for j in idx], axis=1)  # (draws, m)
            red = setup.reductions(e, seeds[e])  # (cand, draws, m)
            new_var = np.maximum(var[None] - red, 0.0)
            fixed = stage.measured_cov(idx)
            info_new = _information(np.broadcast_to(setup.J[:, idx, :], (len(setup.cand),) + setup.J[:, idx, :].shape),
                                    fixed, new_var)  # (cand, d, d)
            totals = (total - infos[e])[None] + info_new
            after = np.linalg.inv(totals)[:, widest, widest]
            gain = (base - after) / cost
            k = int(np.argmax(gain))
            if gain[k] > best_score:
                best, best_score = (e, k), float(gain[k])
            plain = _plain_reduction(setup, e, seeds[e], red) / cost
            kf = int(np.argmax(plain))
            if plain[kf] > fallback_score:
                fallback, fallback_score = (e, kf), float(plain[kf])
        if best is None or best_score <= 1e-12 * base:
            best = fallback
        if best is None:
            break
        take(*best)
    return picks


def _plain_reduction(setup, e: int, seeds: int, red: np.ndarray | None = None) -> np.ndarray:
    """(candidates,) the mean reduction of e's surrogate variance at the draws over the noise
    variance there (measurement + seed scatter + surrogate), from a point at each candidate."""
    idx = setup.stage.blocks[e]
    var = np.stack([setup.var_at_draws(j) for j in idx], axis=1)  # (draws, m)
    red = setup.reductions(e, seeds) if red is None else red
    noise = np.diag(setup.stage.measured_cov(idx))[None, None, :] + var[None]
    return np.mean(red / noise, axis=(1, 2))


def surrogate_noise_ratio(setup, e: int) -> float:
    """e's surrogate variance at the draws over its noise variance (measurement sigma^2 +
    seed scatter), averaged over the draws and e's components."""
    idx = setup.stage.blocks[e]
    var = np.stack([setup.var_at_draws(j) for j in idx], axis=1)
    noise = np.maximum(np.diag(setup.stage.measured_cov(idx)), 1e-300)
    return float(np.mean(var / noise[None, :]))


def _posterior_var(infos: list[np.ndarray], d: int) -> np.ndarray:
    return np.linalg.inv(sum(infos) + PRIOR_PRECISION * np.eye(d)) if infos else np.eye(d) / PRIOR_PRECISION


def identifiability(stage, estimate_u: np.ndarray, costs: list[float | None]) -> dict:
    """Per experiment and parameter: sensitivity and shrink alone; and the next measurement."""
    setup = _Setup(stage, n_cand=0)
    d = stage.d
    paths = [p.path for p in stage.spec.parameters]
    experiments = stage.spec.experiment_list()
    J0 = _gradients(stage, estimate_u[None, :])[0]  # (comps, d)
    _, var0 = stage.predict(estimate_u[None, :])
    infos = [setup.info(e.index) for e in experiments]
    sensitivity, shrink = [], []
    prior_sd = 1.0 / np.sqrt(PRIOR_PRECISION)
    for e in experiments:
        idx = stage.blocks[e.index]
        if idx.size:
            cov = stage.measured_cov(idx) + np.diag(var0[0, idx])
            fisher = J0[idx].T @ np.linalg.solve(cov, J0[idx])
            sens = np.sqrt(np.maximum(np.diag(fisher), 0.0))
        else:
            sens = np.zeros(d)
        alone = np.sqrt(np.diag(_posterior_var([infos[e.index]], d)))
        sensitivity.append({p: float(v) for p, v in zip(paths, sens)})
        shrink.append({p: float(max(0.0, 1.0 - v / prior_sd)) for p, v in zip(paths, alone)})
    widest = _widest(stage)
    now = _posterior_var(infos, d)[widest, widest]
    options = []
    for e, cost in zip(experiments, costs):
        after = _posterior_var(infos + [infos[e.index]], d)[widest, widest]
        gain = float(max(0.0, 1.0 - np.sqrt(after / now)))
        options.append({"experiment": e.name, "kind": e.kind, "shrink": gain, "cpu_s_per_run": cost,
                        "shrink_per_cpu_s": gain / cost if cost else None})
    known = all(o["shrink_per_cpu_s"] is not None for o in options)
    options.sort(key=lambda o: -(o["shrink_per_cpu_s"] if known else o["shrink"]))
    best = options[0]
    return {"sensitivity": sensitivity, "shrink_alone": shrink,
            "next_measurement": {"widest_parameter": paths[widest], "experiment": best["experiment"],
                                 "kind": best["kind"], "options": options, "method": NEXT_METHOD}}
