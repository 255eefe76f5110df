"""Time parameterisation, the sampled reference, and the reference model's CI set."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

from mpc_gantry.errors import InputError
from mpc_gantry.motion.limits import (
    FeedLimits,
    garcia_ballbar_limits,
    garcia_limits,
    yuan_limits,
)
from mpc_gantry.motion.paths import (
    Arc,
    Line,
    ToolPath,
    garcia_ballbar,
    garcia_diagonal,
    garcia_point_to_point,
    yuan_circle,
)
from mpc_gantry.motion.reference import ReferenceModel, time_parameterise

TS = 1e-3


def assert_valid(tr, lim: FeedLimits) -> None:
    """Independent re-check of every property from the raw arrays (not via Trajectory.check)."""
    T = tr.Ts
    p, v, a = tr.p, tr.v, tr.a
    # Model equation r(k+1) = A_r r(k) + B_r a(k), relative to the trajectory's magnitudes.
    b_pos = 0.0 if tr.kind == "euler" else T * T / 2
    res_p = p[1:] - (p[:-1] + T * v[:-1] + b_pos * a[:-1])
    res_v = v[1:] - (v[:-1] + T * a[:-1])
    assert np.max(np.abs(res_p)) <= 1e-12 * np.max(np.abs(p))
    assert np.max(np.abs(res_v)) <= 1e-12 * max(np.max(np.abs(v)), 1e-300)
    # Limits per axis on the sampled values.
    assert np.all(np.abs(v) <= np.array(lim.v_max))
    assert np.all(np.abs(a) <= np.array(lim.a_max))
    if lim.j_max is not None:
        # Recomputed from the positions: third differences / T^3 amplify rounding (~1e-16 m / 1e-9
        # s^3), so this independent recomputation gets a 1e-9 relative allowance; tr.check() below
        # compares (a(k+1) - a(k)) / T with no allowance at all.
        jerk = np.diff(p, n=3, axis=0) / T**3
        assert np.all(np.abs(jerk) <= np.array(lim.j_max) * (1 + 1e-9))
    # At rest at both ends; every sample on the path.
    assert np.all(v[0] == 0) and np.all(v[-1] == 0) and np.all(a[-1] == 0)
    assert np.array_equal(p[0], p[1]) and np.array_equal(p[-1], p[-2])
    assert np.max(tr.path.distance(p)) <= 1e-12
    assert np.allclose(p[0], tr.path.start, atol=1e-15)
    assert np.allclose(p[-1], tr.path.end, atol=1e-15)
    assert np.all(np.diff(tr.s) >= -1e-15)  # never goes backwards
    tr.check()


# --------------------------------------------------------------------------- the papers' cases


def test_yuan_circle_trajectory():
    path = yuan_circle()
    lim = yuan_limits()
    tr = time_parameterise(path, lim, TS)
    assert_valid(tr, lim)
    vmax = np.abs(tr.v).max(axis=0)
    amax = np.abs(tr.a).max(axis=0)
    assert np.all(vmax <= 0.5) and np.all(vmax >= 0.4999)  # both axes reach the 0.5 m/s peak
    assert np.all(amax <= 5.0) and np.all(amax >= 4.999)
    # The circle is completed: samples go past its end and cover every polar angle.
    assert tr.s[-1] == path.length
    on = (tr.s > path.breaks[1]) & (tr.s < path.breaks[2])
    ang = np.sort(np.mod(np.arctan2(tr.p[on, 1], tr.p[on, 0]), 2 * np.pi))
    assert ang[0] < 0.011 and ang[-1] > 2 * np.pi - 0.011 and np.max(np.diff(ang)) < 0.011
    # Constant 0.5 m/s on the circle (chord speed 2 rho sin(w T / 2) / T, w = 10 rad/s).
    speed = np.hypot(tr.v[on, 0], tr.v[on, 1])[2:-2]
    chord = 2 * 0.05 * math.sin(10 * TS / 2) / TS
    assert np.allclose(speed, chord, atol=1e-6)
    # Hand-computed duration: accelerate 0.1 s (0.025 m), cruise 0.025 m (0.05 s), circle
    # 2 pi 0.05 / 0.5 s, cruise 0.05 s, decelerate 0.1 s, plus 5 + 5 samples of rest.
    expected = 0.1 + 0.05 + 2 * math.pi * 0.05 / 0.5 + 0.05 + 0.1 + 10 * TS
    assert abs(tr.duration - expected) <= 2 * TS


def test_yuan_circle_box_only_limits():
    lim = yuan_limits(constant_feed=False)
    tr = time_parameterise(yuan_circle(), lim, TS)
    assert_valid(tr, lim)
    # Without the feed cap the speed along the circle exceeds 0.5 m/s away from the axes.
    assert np.hypot(tr.v[:, 0], tr.v[:, 1]).max() > 0.52


def test_garcia_point_to_point_jerk_limited():
    lim = garcia_limits()  # 26.5 ms jerk time on the beam axis
    assert lim.j_max[1] == pytest.approx(20.0 / 0.0265)
    tr = time_parameterise(garcia_point_to_point(), lim, TS)
    assert_valid(tr, lim)
    jerk = np.abs(np.diff(tr.p[:, 1], n=3)) / TS**3  # rounding allowance: see assert_valid
    assert jerk.max() <= 20.0 / 0.0265 * (1 + 1e-9)
    assert jerk.max() >= 0.95 * 20.0 / 0.0265  # the limit is actually used
    assert np.all(tr.p[:, 0] == 0.2)  # the head does not move
    # Hand value: ramp to 2 m/s in v/a + t_j = 0.1265 s over 0.1265 m, twice, cruise the rest.
    expected = 2 * 0.1265 + (0.4 - 2 * 0.1265) / 2.0 + 10 * TS
    assert abs(tr.duration - expected) <= 2 * TS
    # Without jerk time the move is shorter (0.3 s of motion) and the jerk is far higher.
    tr0 = time_parameterise(garcia_point_to_point(), garcia_limits(None), TS)
    assert_valid(tr0, garcia_limits(None))
    assert abs(tr0.duration - (0.3 + 10 * TS)) <= 2 * TS
    assert np.abs(np.diff(tr0.p[:, 1], n=3)).max() / TS**3 > 5 * 20.0 / 0.0265


def test_garcia_diagonal_axes_identical():
    lim = garcia_limits(None)
    tr = time_parameterise(garcia_diagonal(), lim, TS)
    assert_valid(tr, lim)
    assert np.allclose(tr.p[:, 0], tr.p[:, 1], atol=1e-15)
    assert np.abs(tr.v).max() >= 1.999 and np.abs(tr.a).max() >= 19.99


def test_garcia_ballbar():
    lim = garcia_ballbar_limits()
    path = garcia_ballbar()
    tr = time_parameterise(path, lim, TS, ds=4e-4)
    assert_valid(tr, lim)
    assert np.abs(tr.a).max() <= 16.0 and np.abs(tr.a).max() >= 15.9
    speed = np.hypot(tr.v[:, 0], tr.v[:, 1])
    lap = np.searchsorted(path.breaks, tr.s, side="right") - 1
    v_c = math.sqrt(16 * 0.1)
    # Lap 2 at the constant speed; lap 1 mostly accelerating, lap 3 mostly decelerating.
    assert np.allclose(speed[lap == 1], v_c, rtol=1e-3)
    assert speed[lap == 0].max() <= v_c and speed[lap == 2].max() <= v_c
    assert np.mean(np.diff(speed[lap == 0]) >= -1e-9) > 0.9
    assert np.mean(np.diff(speed[lap == 2]) <= 1e-9) > 0.9
    # Hand values: lap 2 takes 2 pi rho / v_c; lap 1 at least v_c / a_t (a_t = v_c^2 / (4 pi rho)),
    # a little more where the per-axis box (not a_t) limits the acceleration.
    assert abs(np.sum(lap == 1) * TS - 2 * math.pi * 0.1 / v_c) <= 2 * TS
    t_acc = v_c / lim.a_path
    assert t_acc - 2 * TS <= np.sum(lap == 0) * TS - 5 * TS <= 1.01 * t_acc


# ------------------------------------------------------------------------- property tests

seg_len = st.floats(0.01, 0.4)
limit = st.floats(0.05, 3.0)


@settings(max_examples=15, deadline=None)
@given(
    st.floats(-math.pi, math.pi), seg_len, st.floats(-2.5, 2.5), seg_len,
    limit, limit, st.floats(1.0, 30.0), st.floats(1.0, 30.0),
)
def test_polyline_with_corner_respects_limits_and_stops(ang, l1, turn, l2, vx, vy, ax, ay):
    p0 = np.zeros(2)
    p1 = p0 + l1 * np.array([math.cos(ang), math.sin(ang)])
    p2 = p1 + l2 * np.array([math.cos(ang + turn), math.sin(ang + turn)])
    path = ToolPath([Line(p0, p1), Line(p1, p2)])
    lim = FeedLimits(v_max=(vx, vy), a_max=(ax, ay))
    tr = time_parameterise(path, lim, TS, ds=1e-3)
    assert_valid(tr, lim)
    if 1 in path.corners:
        # Around the corner the mean velocity over one sample is at most a_max * Ts.
        k = int(np.searchsorted(tr.s, path.breaks[1]))
        near = np.hypot(tr.v[k - 1 : k + 1, 0], tr.v[k - 1 : k + 1, 1]).min()
        assert near <= 2 * max(ax, ay) * TS


@settings(max_examples=10, deadline=None)
@given(
    st.floats(0.02, 0.3), st.floats(-math.pi, math.pi), st.floats(0.5, 7.0), st.booleans(),
    limit, limit, st.floats(1.0, 30.0), st.floats(1.0, 30.0),
)
def test_arcs_respect_limits(rho, th0, sweep, cw, vx, vy, ax, ay):
    arc = Arc((0.0, 0.0), rho, th0, -sweep if cw else sweep)
    t_end = arc.tangent(arc.length)[0]
    path = ToolPath([arc, Line(arc.end, arc.end + 0.05 * t_end)])
    lim = FeedLimits(v_max=(vx, vy), a_max=(ax, ay))
    tr = time_parameterise(path, lim, TS, ds=1e-3)
    assert_valid(tr, lim)


@settings(max_examples=10, deadline=None)
@given(st.floats(0.02, 0.5), st.floats(-math.pi, math.pi), limit, st.floats(2.0, 30.0),
       st.floats(0.005, 0.05))
def test_jerk_limited_lines(L, ang, v, a, tj):
    path = ToolPath([Line((0.0, 0.0), (L * math.cos(ang), L * math.sin(ang)))])
    lim = FeedLimits.with_jerk_time((v, v), (a, a), tj)
    tr = time_parameterise(path, lim, TS)
    assert_valid(tr, lim)


def test_jerk_limited_arc_run():
    path = yuan_circle()
    lim = FeedLimits.with_jerk_time((0.5, 0.5), (5.0, 5.0), 0.0265)
    tr = time_parameterise(path, lim, TS)
    assert_valid(tr, lim)
    # It must stop where the curvature jumps (line -> circle), so it is slower than without.
    assert tr.duration > time_parameterise(path, yuan_limits(), TS).duration


# ------------------------------------------------------------------------------ accessors


def test_preview_and_reference_state():
    tr = time_parameterise(garcia_diagonal(), garcia_limits(None), TS)
    model = ReferenceModel(TS)
    r, a = tr.preview(100, 20, 0)
    assert r.shape == (21, 2) and a.shape == (20,)
    for i in range(20):
        assert np.allclose(r[i + 1], model.step(r[i], a[i]), rtol=0, atol=1e-12)
    assert np.array_equal(r[0], tr.reference_state(100, 0))
    # Past the end: the final rest state is held with zero input, consistent with the model.
    r, a = tr.preview(tr.K - 3, 10, 1)
    assert np.all(r[3:] == r[3]) and np.all(a[3:] == 0) and r[3, 1] == 0
    assert np.array_equal(tr.reference_state(tr.K + 50, 1), [0.2, 0.0])
    with pytest.raises(ValueError):
        tr.p[3, 0] = 1.0  # read-only: the checked samples cannot be edited in place
    pos, vel, acc = tr.axis(1)
    assert np.array_equal(pos, tr.p[:, 1]) and np.array_equal(acc, tr.a[:, 1])
    with pytest.raises(InputError):
        tr.axis(2)
    with pytest.raises(InputError):
        tr.preview(0, 0, 0)


def test_check_detects_tampering():
    tr = time_parameterise(garcia_diagonal(), garcia_limits(None), TS)
    bad = tr.p.copy()
    bad[50, 0] += 1e-9  # off the path (and breaks the model)
    import dataclasses

    with pytest.raises(InputError) as exc:
        dataclasses.replace(tr, p=bad).check()
    assert exc.value.field.startswith("trajectory.")
    tighter = FeedLimits(v_max=(1.9, 2.0), a_max=(20.0, 20.0))
    with pytest.raises(InputError) as exc:
        dataclasses.replace(tr, limits=tighter).check()
    assert exc.value.field.startswith("trajectory.v[")


# ----------------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(v_max=(0.0, 1.0), a_max=(1.0, 1.0)), "limits.v_max[0]"),
        (dict(v_max=(1.0, -1.0), a_max=(1.0, 1.0)), "limits.v_max[1]"),
        (dict(v_max=(1.0, 1.0), a_max=(1.0, float("nan"))), "limits.a_max[1]"),
        (dict(v_max=(1.0, 1.0), a_max=(1.0, 1.0), j_max=(0.0, 1.0)), "limits.j_max[0]"),
        (dict(v_max=(1.0,), a_max=(1.0, 1.0)), "limits.v_max"),
        (dict(v_max=(1.0, 1.0), a_max=(1.0, 1.0), v_path=0.0), "limits.v_path"),
        (dict(v_max=(1.0, 1.0), a_max=(1.0, 1.0), workspace=((0, -1), (0, 1))),
         "limits.workspace"),
    ],
)
def test_bad_limits(kwargs, field):
    with pytest.raises(InputError) as exc:
        FeedLimits(**kwargs)
    assert exc.value.field == field


def test_bad_time_parameterisation_inputs():
    lim = yuan_limits()
    with pytest.raises(InputError) as exc:
        time_parameterise(yuan_circle(), lim, 0.0)
    assert exc.value.field == "Ts"
    with pytest.raises(InputError) as exc:
        time_parameterise(yuan_circle(), lim, TS, kind="rk4")
    assert exc.value.field == "kind"
    with pytest.raises(InputError) as exc:
        time_parameterise("G1 X1", lim, TS)
    assert exc.value.field == "path"
    # A path leaving the workspace names the segment.
    ws = FeedLimits(v_max=(0.5, 0.5), a_max=(5, 5), workspace=((-0.055, 0.055), (-0.04, 1.5)))
    with pytest.raises(InputError) as exc:
        time_parameterise(yuan_circle(), ws, TS)
    assert exc.value.field == "path.segments[0]"
    # Disconnected path, NaN coordinate: refused when the path is built.
    with pytest.raises(InputError) as exc:
        ToolPath([Line((0, 0), (1, 0)), Line((1.1, 0), (2, 0))])
    assert exc.value.field == "path.segments[1]"
    with pytest.raises(InputError) as exc:
        ToolPath([Line((0, 0), (1, float("nan")))])
    assert exc.value.field == "Line.p1"


def test_limits_unreachable_on_samples_raises():
    # With a single try at the exact limits, rounding in the differences exceeds them.
    with pytest.raises(InputError) as exc:
        time_parameterise(garcia_diagonal(), garcia_limits(None), TS, max_tries=1)
    assert exc.value.field.startswith("trajectory.")


def test_reference_stays_in_reference_ci_set():
    """The sampled reference is a trajectory of the model within the box, so it must lie in the
    model's maximal CI set and use admissible inputs."""
    lim = FeedLimits(v_max=(0.5, 0.5), a_max=(5.0, 5.0), workspace=((-0.06, 0.06), (-0.06, 0.06)))
    tr = time_parameterise(yuan_circle(), lim, TS)
    model = ReferenceModel(TS)
    for i in range(2):
        ci = model.ci_set(0.06, 0.5, 5.0)
        r = np.column_stack([tr.p[:, i], tr.v[:, i]])
        assert np.all(ci.contains(r, tol=1e-12))
        for k in range(0, tr.K, 37):
            lo, hi = ci.admissible_inputs(r[k])
            assert lo - 1e-9 <= tr.a[k, i] <= hi + 1e-9


# ---------------------------------------------------------------------- reference CI set


def test_reference_model_matrices():
    e = ReferenceModel(0.002)
    z = ReferenceModel(0.002, kind="zoh")
    assert np.array_equal(e.A_r, [[1, 0.002], [0, 1]]) and np.array_equal(e.B_r, [0, 0.002])
    assert np.allclose(z.B_r, [0.002**2 / 2, 0.002])
    assert np.allclose(e.step([1.0, 2.0], 3.0), [1.004, 2.006])
    with pytest.raises(InputError):
        ReferenceModel(-1.0)
    with pytest.raises(InputError):
        ReferenceModel(1e-3, kind="exact")


def _feasible_forever(model: ReferenceModel, r0, x_max, v_max, a_max, N, terminal_rest):
    """LP (HiGHS): is there a_0..a_{N-1} in the box keeping |p|, |v| in the box for N steps
    (and, optionally, ending at rest, which is invariant)?"""
    if abs(r0[0]) > x_max or abs(r0[1]) > v_max:
        return False
    A, B = model.A_r, model.B_r
    # r_k = A^k r0 + sum_{i<k} A^{k-1-i} B a_i
    rows, rhs = [], []
    Apow = [np.linalg.matrix_power(A, k) for k in range(N + 1)]
    for k in range(1, N + 1):
        G = np.zeros((2, N))
        for i in range(k):
            G[:, i] = Apow[k - 1 - i] @ B
        free = Apow[k] @ np.asarray(r0)
        for j, bound in ((0, x_max), (1, v_max)):
            rows += [G[j], -G[j]]
            rhs += [bound - free[j], bound + free[j]]
        if k == N and terminal_rest:
            A_eq, b_eq = G[1:2], np.array([-free[1]])
    res = linprog(
        np.zeros(N), A_ub=np.array(rows), b_ub=np.array(rhs),
        A_eq=A_eq if terminal_rest else None, b_eq=b_eq if terminal_rest else None,
        bounds=[(-a_max, a_max)] * N, method="highs",
    )
    return res.status == 0


@pytest.mark.parametrize("kind", ["euler", "zoh"])
def test_ci_set_is_the_maximal_ci_set(kind):
    T, xm, vm, am = 0.01, 0.1, 0.5, 5.0  # T a = 0.05 m/s: about ten braking steps
    model = ReferenceModel(T, kind)
    ci = model.ci_set(xm, vm, am)
    N = 40
    rng = np.random.default_rng(1)
    # States on the boundary, pushed slightly in or out along the p axis.
    vs = rng.uniform(-vm, vm, 60)
    for v in vs:
        # largest p in the set at this v (upper facets only bind for v > 0)
        hp = ci.H[:, 0]
        mask = hp > 0
        p_hi = np.min((ci.h[mask] - ci.H[mask, 1] * v) / hp[mask])
        assert _feasible_forever(model, [p_hi - 1e-7, v], xm, vm, am, N, True)
        assert not _feasible_forever(model, [p_hi + 1e-6, v], xm, vm, am, N, False)


@pytest.mark.parametrize("kind", ["euler", "zoh"])
def test_ci_set_vertices_are_controllable_and_theta_matches_brute_force(kind):
    T, xm, vm, am = 0.01, 0.1, 0.5, 5.0
    model = ReferenceModel(T, kind)
    ci = model.ci_set(xm, vm, am)
    # Vertices: intersections of facet pairs that satisfy all facets.
    H, h = ci.H, ci.h
    verts = []
    for i in range(len(h)):
        for j in range(i + 1, len(h)):
            M = H[[i, j]]
            if abs(np.linalg.det(M)) < 1e-14:
                continue
            x = np.linalg.solve(M, h[[i, j]])
            if np.all(H @ x <= h + 1e-12):
                verts.append(x)
    assert len(verts) >= 4
    a_grid = np.linspace(-am, am, 20001)
    for x in verts:
        nxt = model.step(np.broadcast_to(x, (a_grid.size, 2)), a_grid)
        inside = np.all(nxt @ H.T <= h + 1e-12, axis=1)
        assert inside.any()  # some admissible input keeps the vertex in the set (CI)
        lo, hi = ci.admissible_inputs(x)
        ga = a_grid[inside]
        assert lo <= ga.min() + 1e-9 and hi >= ga.max() - 1e-9
        assert ga.min() <= lo + 2 * (a_grid[1] - a_grid[0])
        assert ga.max() >= hi - 2 * (a_grid[1] - a_grid[0])
    with pytest.raises(InputError):
        ci.admissible_inputs([xm, vm])  # outside: moving out at full speed from the edge


# ----------------------------------------------------------------------- ZOH reference model


@pytest.mark.parametrize(
    "path, lim",
    [
        (garcia_point_to_point(), garcia_limits()),
        (garcia_diagonal(), garcia_limits(None)),
        (
            ToolPath([Line((0, 0), (0.1, 0)), Line((0.1, 0), (0.1, 0.05)),
                      Line((0.1, 0.05), (0, 0))]),
            garcia_limits(0.0265, jerk_on_head=True),
        ),
    ],
)
def test_zoh_reference_on_lines(path, lim):
    tr = time_parameterise(path, lim, TS, kind="zoh")
    assert tr.kind == "zoh"
    assert_valid(tr, lim)  # includes r(k+1) = A_r r + B_r a with B_r = [T^2/2, T]
    # Discrete-time optimal within a few samples of the continuous-time Euler profile.
    assert abs(tr.duration - time_parameterise(path, lim, TS).duration) <= 3 * TS * (
        1 + len(path.corners)
    )
    ci = ReferenceModel(TS, "zoh").ci_set(0.3, 2.0, 20.0)
    for i in range(2):
        assert np.all(ci.contains(np.column_stack([tr.p[:, i], tr.v[:, i]]), tol=1e-12))


def test_zoh_reference_refuses_arcs():
    with pytest.raises(InputError) as exc:
        time_parameterise(yuan_circle(), yuan_limits(), TS, kind="zoh")
    assert exc.value.field == "kind"


# ------------------------------------------------------------------- optimality, G1 paths


@settings(max_examples=12, deadline=None)
@given(st.floats(0.005, 0.3), st.floats(-math.pi, math.pi), st.floats(0.05, 3.0),
       st.floats(1.0, 40.0))
def test_line_profile_is_the_bang_bang_optimum(L, ang, V, A):
    """Along a line at 45 degrees off an axis the per-axis limits scale by 1/|t_i|; the
    time-optimal profile is bang-coast-bang with a hand-computable duration."""
    t = np.array([math.cos(ang), math.sin(ang)])
    path = ToolPath([Line((0.0, 0.0), tuple(L * t))])
    lim = FeedLimits(v_max=(V, V), a_max=(A, A))
    Vs = V / np.max(np.abs(t))
    As = A / np.max(np.abs(t))
    # The grid interval that holds a switch (accelerate -> cruise -> brake) cannot follow the
    # optimum inside it: each of the two switches can cost up to about 2 ds / V.
    ds = max(min(L / 500, Vs**2 / As / 100), L / 3000)
    tr = time_parameterise(path, lim, TS, ds=ds)
    assert_valid(tr, lim)
    T = L / Vs + Vs / As if L >= Vs**2 / As else 2.0 * math.sqrt(L / As)
    assert tr.duration >= T + 10 * TS - TS  # never faster than the optimum (up to sampling)
    assert tr.duration <= T + 10 * TS + TS + 4 * ds / Vs


@settings(max_examples=8, deadline=None)
@given(
    st.lists(
        st.tuples(st.floats(0.005, 0.1), st.floats(0.01, 0.2), st.floats(-4.0, 4.0)),
        min_size=1, max_size=3,
    ),
    st.floats(0.1, 1.0), st.floats(2.0, 20.0), st.one_of(st.none(), st.floats(0.05, 1.0)),
)
def test_tangent_continuous_line_arc_paths(pieces, V, A, v_path):
    """Random G1 paths (line, tangent arc, line, ...): limits, rest, on-path, model."""
    segs = []
    p = np.zeros(2)
    heading = 0.3
    for length, rho, sweep in pieces:
        t = np.array([math.cos(heading), math.sin(heading)])
        segs.append(Line(p, p + length * t))
        p = p + length * t
        if abs(sweep) < 0.05:
            continue
        side = 1.0 if sweep > 0 else -1.0
        c = p + side * rho * np.array([-t[1], t[0]])
        th0 = math.atan2(p[1] - c[1], p[0] - c[0])
        arc = Arc(c, rho, th0, sweep)
        segs.append(arc)
        p = arc.end
        heading += sweep
    path = ToolPath(segs)
    assert path.corners == ()
    lim = FeedLimits(v_max=(V, V), a_max=(A, A), v_path=v_path)
    tr = time_parameterise(path, lim, TS, ds=5e-4)
    assert_valid(tr, lim)
    if v_path is not None:
        assert np.hypot(tr.v[:, 0], tr.v[:, 1]).max() <= v_path


def test_constant_speed_circle_lap_time():
    # Feed cap far below what the axes allow on this circle: one lap at v_path exactly.
    rho, vp = 0.1, 0.2  # v^2/rho = 0.4 m/s^2 << 10
    arc = Arc((0.0, 0.0), rho, 0.0, 2 * math.pi)
    path = ToolPath([Line((rho, -0.05), (rho, 0.0)), arc, Line((rho, 0.0), (rho, 0.05))])
    lim = FeedLimits(v_max=(1.0, 1.0), a_max=(10.0, 10.0), v_path=vp)
    tr = time_parameterise(path, lim, TS)
    assert_valid(tr, lim)
    on = (tr.s > path.breaks[1]) & (tr.s < path.breaks[2])
    assert abs(on.sum() * TS - 2 * math.pi * rho / vp) <= 2 * TS


@settings(max_examples=10, deadline=None)
@given(
    st.floats(0.02, 0.3), st.floats(0.3, 7.0), st.booleans(), st.floats(0.1, 2.0),
    st.floats(2.0, 30.0), st.floats(0.005, 0.05), st.one_of(st.none(), st.floats(0.05, 1.0)),
)
def test_jerk_limited_line_arc_paths(rho, sweep, cw, V, A, tj, v_path):
    """The conservative arc bounds (Euclidean norms of a and j) must hold per axis on samples."""
    arc = Arc((0.0, 0.0), rho, 0.0, -sweep if cw else sweep)
    t0 = arc.tangent(0.0)[0]
    t1 = arc.tangent(arc.length)[0]
    path = ToolPath([Line(arc.start - 0.05 * t0, arc.start), arc,
                     Line(arc.end, arc.end + 0.05 * t1)])
    lim = FeedLimits.with_jerk_time((V, V), (A, A), tj, v_path=v_path)
    tr = time_parameterise(path, lim, TS)
    assert_valid(tr, lim)
    # It stops at both curvature breaks (line -> arc -> line).
    for i in path.curvature_breaks:
        k = int(np.searchsorted(tr.s, path.breaks[i]))
        assert np.hypot(tr.v[k - 1 : k + 1, 0], tr.v[k - 1 : k + 1, 1]).min() <= 2 * A * TS
