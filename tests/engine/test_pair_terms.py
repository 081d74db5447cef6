"""The two-pass pair kernel (pair_terms, then add_pair_terms) against a plain per-pair
loop written from shared/reference/contact-law.md, and the vectorisation it was written for.

The reference sums each particle's contacts in list order, as the kernel does; the kernel
groups a contact's three torques before adding them (a rounding-level difference), hence
the tolerance."""

import json
import os
import subprocess
import sys
from pathlib import Path

import llvmlite.binding as llvm
import numpy as np
import pytest

from engine.contact_law import ContactLaw, FrictionSpring, seed_table1_law
from engine.kernels import history_columns
from engine.simulation import LEGACY_HISTORY_COLUMNS, Simulation

REPO = Path(__file__).resolve().parents[2]


def capped(xi, v, k, g, mu, fn_abs):
    """f = -k xi - g v, capped at mu |f_n|; a capped spring is reset to match (Luding 2008)."""
    f = -k * xi - g * v
    norm = np.linalg.norm(f)
    if norm > mu * fn_abs:
        f = f * (mu * fn_abs) / norm
        xi = -(f + g * v) / k if k > 0 else np.zeros(3)
    return xi, f


def full_rows(sim: Simulation, rows: np.ndarray) -> np.ndarray:
    """History rows of the kernel's layout as nine columns [xi_t, xi_r, xi_o], zero for a
    mode it does not store."""
    full = np.zeros(rows.shape[:-1] + (9,))
    for mode, start in history_columns(sim.k).items():
        c = LEGACY_HISTORY_COLUMNS[mode]
        full[..., c:c + 3] = rows[..., start:start + 3]
    return full


def kernel_rows(sim: Simulation, full: np.ndarray) -> np.ndarray:
    """full_rows' inverse: the columns of the modes the kernel stores."""
    cols = [LEGACY_HISTORY_COLUMNS[mode] + c for mode in history_columns(sim.k) for c in range(3)]
    return full[..., cols]


def reference(sim: Simulation, dt: float):
    """Forces, torques and springs (in the kernel's layout) after one evaluation, pair by
    pair in list order."""
    law = sim.law
    s, r, o = law.sliding, law.rolling, law.torsion
    frc = sim.mass[:, None] * sim.gravity[None, :]
    trq = np.zeros_like(frc)
    hist = full_rows(sim, sim.hist)
    for i in range(len(sim.rad)):
        for p in range(sim.nb_start[i], sim.nb_start[i + 1]):
            j = int(sim.nb_j[p])
            x = sim.pos[i] - sim.pos[j]
            d = np.linalg.norm(x)
            ri, rj = sim.rad[i], sim.rad[j]
            delta = ri + rj - d
            if delta <= 0:  # not touching: no force, springs deleted
                hist[p] = 0.0
                continue
            n = x / d
            ai, aj = ri - delta / 2, rj - delta / 2
            dv = sim.vel[i] - sim.vel[j]
            vr = dv - ai * np.cross(sim.omg[i], n) - aj * np.cross(sim.omg[j], n)
            vn = np.dot(vr, n)
            fn = law.normal_stiffness_n_m * delta - law.normal_damping_n_s_m * vn
            vt = vr - vn * n
            d_eff = 2 * ri * rj / (ri + rj)
            dw = sim.omg[i] - sim.omg[j]
            v_roll = -d_eff * np.cross(n, dw)
            v_tor = d_eff * np.dot(dw, n) * n

            def turned(xi):  # the spring turned with the contact (first order in dt)
                return xi - np.dot(xi, dv) * dt / d * n

            xi_t, ft = capped(turned(hist[p, 0:3]) + vt * dt, vt, s.stiffness_n_m, s.damping_n_s_m, s.friction,
                              abs(fn))
            xi_r, fr = capped(turned(hist[p, 3:6]) + v_roll * dt, v_roll, r.stiffness_n_m, r.damping_n_s_m,
                              r.friction, abs(fn))
            xi_o, fo = capped(np.dot(hist[p, 6:9] + v_tor * dt, n) * n, v_tor, o.stiffness_n_m, o.damping_n_s_m,
                              o.friction, abs(fn))
            hist[p] = np.concatenate([xi_t, xi_r, xi_o])
            f = fn * n + ft
            frc[i] += f
            frc[j] -= f
            trq[i] += -ai * np.cross(n, ft) + d_eff * np.cross(n, fr) + d_eff * fo
            trq[j] += -aj * np.cross(n, ft) - d_eff * np.cross(n, fr) - d_eff * fo
    return frc, trq, kernel_rows(sim, hist)


def evaluate(sim: Simulation) -> None:
    """One force evaluation at the current state with the kernel, springs advanced by dt."""
    sim.k.compute_forces(sim.pos, sim.vel, sim.omg, sim.rad, sim.mass, sim.frc, sim.trq, sim.nb_start, sim.nb_j,
                         sim.pair_i, sim.hist, sim.pflag, sim.inc_start, sim.slot_of, sim.slot, sim.block, sim.w_axis,
                         sim.w_pos, sim.w_sign, sim.whist, sim.wflag, sim.wl_start, sim.wl_w, sim.mesh.arrays(), sim._law, sim._wlaw,
                         sim.gravity, sim.dt_s, sim.stats)


def cloud(law, n, rng, **options):
    """A dense random cloud of spheres, moving and spinning: many overlaps."""
    rad = rng.uniform(0.004, 0.006, n)
    return Simulation(rng.random((n, 3)) * 0.055, rad, 2000.0, law, [], 1e-5,
                      velocity_m_s=rng.normal(0, 0.5, (n, 3)), angular_velocity_rad_s=rng.normal(0, 50.0, (n, 3)),
                      **options)


@pytest.mark.parametrize("threaded", [False, True])
def test_two_pass_kernel_matches_a_per_pair_loop(threaded):
    rng = np.random.default_rng(21)
    sim = cloud(seed_table1_law(), 300, rng, threads=1, threaded=threaded)
    m = int(sim.nb_start[-1])
    sim.hist[:m] = rng.normal(0, 2e-4, (m, 9))  # stretched springs, many beyond their cap
    sim.pflag[:m] = 1  # all touched last step: those that do not touch now lose their springs
    frc, trq, hist = reference(sim, sim.dt_s)
    evaluate(sim)
    touching = sim.pflag[:m].astype(bool)
    assert 200 < touching.sum() < m  # touching and listed-only pairs both present
    assert np.all(sim.hist[:m][~touching] == 0.0)
    np.testing.assert_allclose(sim.hist[:m], hist[:m], rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(sim.frc, frc, rtol=0, atol=1e-11 * np.abs(frc).max())
    np.testing.assert_allclose(sim.trq, trq, rtol=0, atol=1e-11 * np.abs(trq).max())
    assert sim.stats[sim.k.ST_MAX_OVERLAP_RATIO] == pytest.approx(max(
        (sim.rad[i] + sim.rad[j] - np.linalg.norm(sim.pos[i] - sim.pos[j])) / min(sim.rad[i], sim.rad[j])
        for i in range(len(sim.rad)) for j in sim.nb_j[sim.nb_start[i]:sim.nb_start[i + 1]]), rel=1e-12)


@pytest.mark.parametrize("modes", ["S", "R", "T", "ST", "RT"])
def test_a_law_with_some_modes_stores_and_advances_only_their_springs(modes):
    """The history row holds the springs of the modes compiled in, packed (sliding,
    rolling, torsion, each from its own first column): every mode must read and write its
    own columns, whatever comes before it."""
    full = seed_table1_law()
    off = FrictionSpring()
    law = ContactLaw(full.normal_stiffness_n_m, full.normal_damping_n_s_m,
                     full.sliding if "S" in modes else off, full.rolling if "R" in modes else off,
                     full.torsion if "T" in modes else off)
    rng = np.random.default_rng(5)
    sim = cloud(law, 300, rng)
    assert sim.features.tag.replace("-", "") == modes
    assert sim.hist.shape[1] == 3 * len(modes)
    m = int(sim.nb_start[-1])
    sim.hist[:m] = rng.normal(0, 2e-4, (m, 3 * len(modes)))
    sim.pflag[:m] = 1
    frc, trq, hist = reference(sim, sim.dt_s)
    evaluate(sim)
    np.testing.assert_allclose(sim.hist[:m], hist[:m], rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(sim.frc, frc, rtol=0, atol=1e-11 * np.abs(frc).max())
    np.testing.assert_allclose(sim.trq, trq, rtol=0, atol=1e-11 * np.abs(trq).max())


def test_frictionless_law_matches_the_per_pair_loop_with_no_torque():
    law = ContactLaw(2.0e4, 0.5, FrictionSpring(), FrictionSpring(), FrictionSpring())
    sim = cloud(law, 200, np.random.default_rng(3))
    assert sim.features.tag == "---"
    assert sim.hist.shape[1] == sim.scratch_hist.shape[1] == 0  # no spring is stored
    frc, _, _ = reference(sim, sim.dt_s)
    evaluate(sim)
    np.testing.assert_allclose(sim.frc, frc, rtol=0, atol=1e-12 * np.abs(frc).max())
    assert np.all(sim.trq == 0.0)


# LLVM vectorises pair_terms with gathers where its cost model takes gathers to be fast
# (Intel since Skylake); under Haswell's model (the one the engine compiles for on AMD Zen 3,
# engine/numba_target.py) the vector body loads the particles lane by lane and inserts them
# (no vgather), so there the sign is packed arithmetic on 256-bit registers (vsqrtpd on ymm).
# Each check compiles pair_terms for that model (AVX2, so it runs on any AVX2 host) in a
# process of its own: numba's target CPU is fixed per process.
VECTORISE_CHECK = """
import json, sys
import numpy as np
from numba import njit
from engine.contact_law import seed_table1_law
from engine.contact.hertz_mindlin import HertzMindlinLaw
from engine.kernels import Features, load_variant
table1 = seed_table1_law()
hertz = dict(restitution=0.5, sliding_friction=0.5, torsion=table1.torsion)
laws = {
    "linear": (Features(True, True, True), table1),
    "linear_sliding": (Features(True, False, False), table1),
    "hertz_mindlin": (Features(True, True, True, law="hertz_mindlin"),
                      HertzMindlinLaw.of_materials(1e7, 0.3, 1e7, 0.3, rolling=table1.rolling, **hertz)),
    "hertz_mindlin_type_a": (Features(True, False, True, law="hertz_mindlin", rolling_torque=True),
                             HertzMindlinLaw.of_materials(1e7, 0.3, 1e7, 0.3, rolling_torque_friction=0.05, **hertz)),
}
features, law = laws[sys.argv[1]]
k = load_variant(features)
kernel = k.pair_terms
options = {o: v for o, v in kernel.targetoptions.items() if o in ("fastmath", "error_model")}
fresh = njit(pipeline_class=k.NoAliasCompiler, **options)(kernel.py_func)  # compiled here, not cached
pos = np.array([[0.0, 0.0, 0.0], [0.019, 0.0, 0.0]])
terms = np.zeros((k.OUT_ROWS, 1))
width = k.HISTORY_WIDTH
fresh(np.uint64(1), np.zeros(1, dtype=np.int64), np.ones(1, dtype=np.int64), np.zeros(1, dtype=np.int64),
      np.zeros((1, width)), pos, np.zeros((2, 3)), np.zeros((2, 3)), np.full(2, 0.01), np.full(2, 8.4e-3),
      np.zeros((width, 1)), terms, law.constants(), 1e-5)
asm = next(iter(fresh.inspect_asm().values()))
lines = asm.splitlines()
print(json.dumps({"gathers": asm.count("vgather"),
                  "packed_sqrt": sum("vsqrtpd" in line and "ymm" in line for line in lines),
                  "force": terms[0, 0]}))
"""


#: Haswell's instruction set (AVX2, FMA, no AVX-512): the cost model judges a 4-wide body, on
#: every host; with the host's AVX-512 the 8-wide body is worth it where the 4-wide is not
#: (57033c0's pair_terms: vector on the Zen 5 host, scalar under these features)
HASWELL_FEATURES = ("+64bit,+avx,+avx2,+bmi,+bmi2,+cmov,+cx16,+cx8,+f16c,+fma,+fxsr,+lzcnt,+mmx,+movbe,"
                    "+popcnt,+sahf,+sse,+sse2,+sse3,+sse4.1,+sse4.2,+ssse3,+xsave")


def vectorise_check(cpu: str, law: str, features: str | None = None) -> dict:
    env = dict(os.environ, NUMBA_CPU_NAME=cpu)
    if features is not None:
        env["NUMBA_CPU_FEATURES"] = features
    done = subprocess.run([sys.executable, "-c", VECTORISE_CHECK, law], env=env, cwd=REPO, capture_output=True,
                          text=True, timeout=600, check=False)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.mark.skipif("avx2" not in llvm.get_host_cpu_features().flatten(), reason="needs AVX2 gathers")
def test_pair_terms_is_vectorised():
    """The conditions the vectoriser needs are easy to break without noticing (a division
    inside a branch, a signed index, a missing noalias): look for the gathers in the code."""
    found = vectorise_check("skylake", "linear")
    assert found["gathers"] > 0, "pair_terms was not vectorised"
    assert found["force"] == pytest.approx(-20.0)  # k_n x 1 mm of overlap, pushing the first away


@pytest.mark.skipif("avx2" not in llvm.get_host_cpu_features().flatten(), reason="needs AVX2")
@pytest.mark.parametrize("law", ["linear", "linear_sliding", "hertz_mindlin", "hertz_mindlin_type_a"])
def test_pair_terms_is_vectorised_under_haswells_model_for_every_law_with_friction(law):
    """Under Haswell's cost model the vector body is only just worth it: a constant of the law
    loaded inside a select (the Coulomb cap's reset spring) sank into a branch and left every
    law with friction scalar on AMD Zen 3, 1.4x slower a collapse step, with no test noticing
    (docs/benchmarks.md, "Why the kernel is as it is: the reset spring formed unconditionally").
    Compiled with Haswell's features too, so that an AVX-512 host judges the same 4-wide body."""
    found = vectorise_check("haswell", law, HASWELL_FEATURES)
    assert found["packed_sqrt"] > 0, f"pair_terms of {law} was not vectorised under Haswell's model"
    assert found["force"] < 0.0  # the overlap pushes the first sphere away


def test_a_pairs_terms_do_not_depend_on_where_it_falls_in_the_chunk():
    """pair_terms runs fastmath (fma, approximate functions), which would give a scalar
    remainder other bits than a vector lane; pad_pairs puts every pair in the vector body,
    so a pair's terms and springs are bitwise the same wherever it sits in a chunk and
    however many pairs the chunk has (the skin and thread independence rest on this)."""
    rng = np.random.default_rng(5)
    sim = cloud(seed_table1_law(), 300, rng)
    k = sim.k
    listed = int(sim.nb_start[-1])
    pi, pj = sim.pair_i[:listed].astype(np.int64), sim.nb_j[:listed].astype(np.int64)
    gap = np.linalg.norm(sim.pos[pi] - sim.pos[pj], axis=1) - sim.rad[pi] - sim.rad[pj]
    touching = np.flatnonzero(gap < 0)
    hist = rng.normal(0, 2e-4, (listed, 9))

    def terms_of(order):
        n = len(order)
        ti, tj, touch = (np.zeros(n + k.PAD, dtype=np.int64) for _ in range(3))
        ti[:n], tj[:n], touch[:n] = pi[touching[order]], pj[touching[order]], touching[order]
        springs = np.zeros((9, n + k.PAD))
        out = np.zeros((k.OUT_ROWS, n + k.PAD))
        padded = k.pad_pairs(n, ti, tj, touch)
        assert padded % k.PAD == 0 and padded >= n
        k.pair_terms(np.uint64(padded), ti, tj, touch, hist, sim.pos, sim.vel, sim.omg, sim.rad, sim.mass,
                     springs, out, sim._law, sim.dt_s)
        return out[:, :n], springs[:, :n]

    every = np.arange(touching.size)
    assert touching.size > 3 * k.PAD
    out, springs = terms_of(every)
    for order in (every[::-1], every[5:42], every[1:2 * k.PAD + 3], *[[q] for q in range(0, touching.size, 17)]):
        part_out, part_springs = terms_of(np.asarray(order))
        assert np.array_equal(part_out, out[:, order]) and np.array_equal(part_springs, springs[:, order])
