"""The exact re-solve: verified placements from MPCC, pinned-QP and neighbour candidates; clean failures."""

import numpy as np
import pytest

from bookshelf_env import sample_instance, verify
from solvers.exact import ExactResolver, ExactResolveSettings, clip_angle, mode_angle_range
from solvers.guesses import guess_from_placement
from solvers.model import BookshelfModel
from solvers.mpcc import MPCCSolver
from solvers.pinned_qp import PinnedQP


@pytest.fixture(scope="module")
def solved():
    """(instance, MPCC result) for the seeds 1_000_000 + i, i < 12, where the MPCC found a point (8)."""
    mpcc = MPCCSolver()
    out = []
    for i in range(12):
        inst = sample_instance(np.random.default_rng(1_000_000 + i))
        r = mpcc.solve(inst, "manual")
        if r.found:
            out.append((inst, r))
    assert len(out) >= 6, "the fixture needs MPCC solutions"
    return out


def test_own_mpcc_solution_resolves_to_a_verified_placement_no_worse_than_the_mpcc(solved):
    resolver = ExactResolver()
    verified = 0
    for inst, mpcc in solved:
        r = resolver.solve(inst, mpcc.x)
        if not r.found:
            continue
        assert (
            r.status == "solved" and r.max_violation <= 1.1e-5
        )  # the rows exactly; the shelf box within bound_slack
        assert r.placement.shape == (inst.n_books + 1, 3)
        # the MPCC's point with its rotations and normals is feasible for the QP: no worse
        assert r.objective <= mpcc.objective + 1e-3 * abs(mpcc.objective)
        verified += verify(inst, r.placement).success
    assert verified >= len(solved) - 2, f"only {verified} of {len(solved)} verified"


def test_pinned_qp_point_on_own_binaries_is_repaired_into_verified_placements(solved):
    qp, resolver = PinnedQP(), ExactResolver()
    bl = qp.binary_layout(solved[0][0])  # the 130-bit layout (solvers.miqp.BinaryLayout)
    raw_ok = fixed_ok = n = 0
    for inst, mpcc in solved:
        p = qp.solve(inst, bl.encode(mpcc.x))
        if not p.found:
            continue
        n += 1
        raw_ok += verify(inst, p.placement).success
        r = resolver.solve(inst, p.x)
        fixed_ok += bool(r.found and verify(inst, r.placement).success)
    assert n >= 5
    assert fixed_ok >= n - 2, f"only {fixed_ok} of {n} pinned-QP points verified after the re-solve"
    assert fixed_ok > raw_ok, "the re-solve must beat the relaxation's own point"


def test_neighbour_solution_is_verified_or_fails_cleanly(solved):
    resolver = ExactResolver()
    found = verified = 0
    for k, (inst, _) in enumerate(solved):
        neighbour = solved[(k + 1) % len(solved)][1]  # another instance's solution, other sizes
        r = resolver.solve(inst, neighbour.x)
        if r.found:
            found += 1
            verdict = verify(inst, r.placement)
            assert verdict.feasible, verdict.violations  # exact geometry; physics may still move it
            assert r.max_violation <= 1.1e-5  # the rows exactly; the shelf box within bound_slack
            verified += verdict.success
        else:
            assert r.placement is None and r.objective is None and r.status != "solved"
    assert verified >= len(solved) // 2
    assert found < len(solved), "some neighbour must be infeasible here (else the test checks nothing)"


def test_known_scene_keeps_the_stored_books_where_they_are(upright_scene):
    inst, placement = upright_scene
    model = BookshelfModel.for_instance(inst)
    r = ExactResolver().solve(inst, guess_from_placement(model, inst.sizes, placement))
    assert r.found and verify(inst, r.placement).success
    # PIQP's relative duality gap is measured against |f| ≈ K(Θ) ~ 1e4 px²: positions to ~1e-3 px
    np.testing.assert_allclose(r.placement[:3], inst.stored_poses, atol=5e-3)
    assert r.objective + model.objective_constant(inst.theta) == pytest.approx(0.0, abs=1e-4)


def test_extras_record_the_fixed_rotations_modes_and_normals(solved):
    resolver = ExactResolver()
    for inst, mpcc in solved:
        r = resolver.solve(inst, mpcc.x)
        if r.x is None:
            continue
        lay = resolver.model_for(inst).layout
        fixed = r.extras
        for b, t in enumerate(fixed["theta"]):
            assert r.x[lay.book(b, "r00")] == pytest.approx(np.cos(t))
            assert r.x[lay.book(b, "r10")] == pytest.approx(np.sin(t))
            assert fixed["modes"][b] == lay.modes(b)[int(np.argmax(r.x[[lay.z(b, m) for m in lay.modes(b)]]))]
        for j, (a0, a1) in enumerate(fixed["normals"]):
            assert (r.x[lay.pair(j, "a0")], r.x[lay.pair(j, "a1")]) == (a0, a1)
            assert np.hypot(a0, a1) == pytest.approx(1.0)
        np.testing.assert_array_equal(r.binaries, mpcc.binaries)
        for j, src in enumerate(fixed["normal_sources"]):
            if src == "lean_face":  # the leaning book's face normal R(θ) e_x
                left, right = lay.pairs[j]
                leaning = right if fixed["modes"][right] == "KL" else left
                t = fixed["theta"][leaning]
                np.testing.assert_allclose(fixed["normals"][j], (np.cos(t), np.sin(t)))


def test_contact_normals_and_bound_slack_each_recover_candidates(solved):
    def count(settings):
        resolver = ExactResolver(settings)
        return sum(resolver.solve(inst, mpcc.x).found for inst, mpcc in solved)

    default = count(ExactResolveSettings())
    assert default > count(ExactResolveSettings(lean_normals="face"))
    assert default > count(ExactResolveSettings(bound_slack=0.0))


def test_exact_violations_agree_with_the_residual(solved):
    inst, mpcc = solved[0]
    cheap = ExactResolver().solve(inst, mpcc.x)
    full = ExactResolver(ExactResolveSettings(exact_violations=True)).solve(inst, mpcc.x)
    assert cheap.found and full.found
    assert set(full.violations) >= {"A", "E", "K", "L"} and not cheap.violations
    assert full.max_violation == pytest.approx(cheap.max_violation, abs=1e-6)


def test_a_rotation_outside_its_mode_is_clipped_into_it(solved):
    inst, mpcc = solved[0]
    resolver = ExactResolver()
    lay = resolver.model_for(inst).layout
    b = lay.in_hand  # always upright, lying left or lying right
    x = mpcc.x.copy()
    for m in lay.modes(b):
        x[lay.z(b, m)] = float(m == "UP")
    x[lay.book(b, "r00")], x[lay.book(b, "r10")] = np.cos(0.3), np.sin(0.3)
    fixed = resolver.fix(inst, x)
    assert b in fixed["clipped"]
    assert np.sin(fixed["theta"][b]) <= resolver.model_config.angle_offset
    assert fixed["theta"][b] == pytest.approx(np.arcsin(0.05), abs=1e-6)


def test_angles_take_the_half_turn_their_mode_needs():
    lo, hi = mode_angle_range("LL", 0.05)
    assert clip_angle(-np.pi / 2, lo, hi) == pytest.approx(np.pi / 2)  # the same rectangle, lying left
    assert clip_angle(0.2, *mode_angle_range("KL", 0.05, min_lean=0.3)) == pytest.approx(0.3, abs=1e-6)
    assert clip_angle(-0.2, *mode_angle_range("KR", 0.05)) == -0.2
    with pytest.raises(ValueError, match="unknown mode"):
        mode_angle_range("XX", 0.05)


def test_an_iteration_cap_is_a_failed_solve_not_an_exception(solved):
    inst, mpcc = solved[0]
    r = ExactResolver(ExactResolveSettings(max_iter=1)).solve(inst, mpcc.x, trial=3)
    assert not r.found and r.status == "max_iter_reached" and r.placement is None
    assert r.trials == 3 and r.iterations == 1 and r.wall_time > 0


def test_one_piqp_object_is_kept_across_instances(solved):
    resolver = ExactResolver()
    for inst, mpcc in solved[:4]:
        resolver.solve(inst, mpcc.x)
    assert len(resolver._solvers) == 1


def test_bad_guesses_and_settings_raise(solved):
    inst, mpcc = solved[0]
    resolver = ExactResolver()
    with pytest.raises(ValueError, match="shape"):
        resolver.solve(inst, mpcc.x[:-1])
    bad = mpcc.x.copy()
    bad[0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        resolver.solve(inst, bad)
    for kwargs, field in (
        ({"normals": "sat"}, "normals"),
        ({"lean_normals": "yes"}, "lean_normals"),
        ({"max_iter": 0}, "max_iter"),
        ({"max_iter": True}, "max_iter"),
        ({"feas_tol": -1.0}, "feas_tol"),
        ({"bound_slack": 1.0}, "bound_slack"),
        ({"kkt_solver": "dense_cholesky"}, "kkt_solver"),
        ({"backend_options": {"no_such_setting": 1}}, "backend_options"),
        ({"backend_options": {"max_iter": 5}}, "max_iter"),
        ({"exact_violations": 1}, "exact_violations"),
    ):
        with pytest.raises(ValueError, match=field):
            ExactResolveSettings(**kwargs)


def test_far_off_guess_is_structurally_valid_and_returns_data(solved):
    inst, mpcc = solved[0]
    x = mpcc.x.copy()
    lay = ExactResolver().model_for(inst).layout
    x[lay.book(0, "x")] = 1e300  # finite, absurd: its separating axes overflow and are replaced
    r = ExactResolver().solve(inst, x)
    assert isinstance(r.found, bool) and r.status
    assert all(np.all(np.isfinite(a)) for a in r.extras["normals"])


def test_the_coefficients_read_in_place_are_the_casadi_functions_own(solved):
    """The re-solve evaluates its coefficient function on kept numpy buffers: the same numbers as
    casadi's ordinary call, and fresh arrays each time (a later call does not overwrite them)."""
    inst = solved[0][0]
    st = ExactResolver()._structure(inst)
    rng = np.random.default_rng(0)
    first = None
    for _ in range(5):
        w, theta = rng.normal(size=st.w_in.size), inst.theta + rng.normal(size=inst.theta.size)
        fast = st.coefficient_values(w, theta)
        plain = [np.asarray(v, dtype=float).ravel() for v in st.coefficients(w, theta)]
        for a, b in zip(fast, plain, strict=True):
            np.testing.assert_array_equal(a, b)
        first = first or (fast, [a.copy() for a in fast])
    for kept, copy in zip(*first, strict=True):
        np.testing.assert_array_equal(kept, copy)


@pytest.mark.parametrize("n_bodies", [3, 4, 6])
def test_separating_axes_finds_the_scalar_twins_gap_on_every_pair(n_bodies):
    """``separating_axes`` (vectorised, each book's normals once) against ``guesses.separating_line``
    (one pair at a time): the same largest gap on rotated rectangles, touching and overlapping ones."""
    from bookshelf_env.geometry import vertices
    from solvers.exact import axis_candidates, separating_axes
    from solvers.guesses import separating_line

    rng = np.random.default_rng(n_bodies)
    pairs = np.array([(i, k) for i in range(n_bodies) for k in range(i + 1, n_bodies)])
    for trial in range(200):
        sizes = rng.uniform(10, 80, size=(n_bodies, 2))
        angles = (
            rng.choice([0.0, np.pi / 2, -np.pi / 2, 0.3], n_bodies)
            if trial % 2
            else rng.uniform(-1.6, 1.6, n_bodies)
        )
        poses = np.column_stack([rng.uniform(0, 200, n_bodies), rng.uniform(0, 60, n_bodies), angles])
        verts = vertices(sizes, poses)
        axes = separating_axes(verts, pairs, axis_candidates(pairs) if trial % 3 else None)
        for (left, right), a in zip(pairs, axes, strict=True):
            twin, _ = separating_line(verts[left], verts[right])
            gap = (verts[right] @ a).min() - (verts[left] @ a).max()
            assert gap == pytest.approx((verts[right] @ twin).min() - (verts[left] @ twin).max(), abs=1e-9)
            assert np.linalg.norm(a) == pytest.approx(1.0)


def test_the_strongest_modes_are_the_layouts_ties_included(solved):
    from solvers.exact import _strongest_modes

    inst = solved[0][0]
    st = ExactResolver()._structure(inst)
    lay = st.model.layout
    rng = np.random.default_rng(1)
    for trial in range(100):
        x = rng.normal(size=lay.n_vars)
        if trial % 2:
            x[lay.z_slice] = rng.integers(0, 2, lay.n_binaries)  # ties: the first in mode order
        modes, z, _ = _strongest_modes(st, x)
        ref_modes, ref_z = lay.strongest_modes(x)
        assert modes == ref_modes
        np.testing.assert_array_equal(z, ref_z)


def _clip_by_the_definition(theta: float, lo: float, hi: float) -> float:
    """θ, θ − π, θ + π in turn, each clipped into [lo, hi]; the first that moves least wins."""
    best, dist = lo, np.inf
    for cand in (theta, theta - np.pi, theta + np.pi):
        clipped = min(max(cand, lo), hi)
        if abs(clipped - cand) < dist:
            best, dist = clipped, abs(clipped - cand)
    return best


def test_clip_angles_picks_what_the_definition_picks_entry_by_entry():
    """The vectorised clip (every body of a candidate at once) against the definition one angle at
    a time, ties and half turns included: the same float, bit for bit; clip_angle is its one entry."""
    from solvers.exact import clip_angles

    rng = np.random.default_rng(3)
    modes = ("UP", "LL", "LR", "KL", "KR")
    for trial in range(300):
        edges = rng.choice([np.pi / 2, -np.pi / 2, 0.0, np.pi], 5)
        theta = edges if trial % 3 == 0 else rng.uniform(-4, 4, 5)
        ranges = [
            mode_angle_range(m, 0.05, min_lean=float(rng.uniform(0, 1)) if trial % 2 else 0.0,
                             rest_tilt=0.02 if trial % 5 == 0 else None)
            for m in rng.choice(modes, 5)
        ]  # fmt: skip
        lo, hi = np.array(ranges).T
        expected = [_clip_by_the_definition(float(t), a, b) for t, a, b in zip(theta, lo, hi, strict=True)]
        assert clip_angles(theta, lo, hi).tolist() == expected
        assert [clip_angle(float(t), a, b) for t, a, b in zip(theta, lo, hi, strict=True)] == expected


def test_the_kept_angle_ranges_follow_the_instance(solved):
    """One resolver across instances of other sizes, back and forth, fixes what a fresh one fixes
    (the mode ranges kept for the last instance are not carried to the next)."""
    resolver = ExactResolver()
    order = [0, 1, 0, 2, 2, 1]
    for k in order:
        inst, mpcc = solved[k]
        for guess in (mpcc.x, solved[(k + 1) % len(solved)][1].x):
            kept, fresh = resolver.fix(inst, guess), ExactResolver().fix(inst, guess)
            np.testing.assert_array_equal(kept["theta"], fresh["theta"])
            np.testing.assert_array_equal(kept["normals"], fresh["normals"])
            assert kept["clipped"] == fresh["clipped"] and kept["modes"] == fresh["modes"]
