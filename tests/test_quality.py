"""Ferrari-Canny Q1: analytic cases, degenerate sets, invariances, the pre-check."""

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize
from scipy.spatial import ConvexHull, QhullError
from scipy.spatial.transform import Rotation

from gmctl.errors import InputError
from gmctl.grasp.quality import (
    DEFAULT_EDGES,
    DEFAULT_MU,
    contact_wrenches,
    ferrari_canny,
    ferrari_canny_batch,
    force_closure_possible,
    tangent_basis,
)
from gmctl.tolerances import Q1_MIN

RADIUS = 0.05
ORIGIN = np.zeros(3)


def _equator_triple(radius=RADIUS):
    angles = 2 * np.pi * np.arange(3) / 3
    normals = np.stack([np.cos(angles), np.sin(angles), np.zeros(3)], axis=1)
    return radius * normals, normals


def _support_minimum(wrenches, seed=0):
    """Independent Q1: min over unit directions d of max_j d . w_j, by sampling then Nelder-Mead."""
    rng = np.random.default_rng(seed)
    directions = rng.normal(size=(40000, 6))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    support = (directions @ wrenches.T).max(axis=1)

    def support_of(x):
        return (wrenches @ (x / np.linalg.norm(x))).max()

    starts = directions[np.argsort(support)[:8]]
    return min(minimize(support_of, start, method="Nelder-Mead",
                        options=dict(xatol=1e-10, fatol=1e-12, maxiter=20000)).fun for start in starts)


def _sphere_contacts(draw_values, k=3):
    """Contacts on a sphere of radius RADIUS with slightly tilted outward normals."""
    values = np.asarray(draw_values).reshape(k, 6)
    directions = values[:, :3] + 1e-3
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    normals = directions + 0.3 * values[:, 3:]
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    return RADIUS * directions, normals


def test_defaults():
    assert DEFAULT_MU == 1.0
    assert DEFAULT_EDGES == 8


def test_symmetric_equator_triple_is_force_closure_and_matches_support_minimum():
    positions, normals = _equator_triple()
    q1 = ferrari_canny(positions, normals, ORIGIN, RADIUS, mu=1.0)
    assert q1 > 0.1
    wrenches, _ = contact_wrenches(positions[None], normals[None], ORIGIN, RADIUS, mu=1.0)
    estimate = _support_minimum(wrenches[0])
    assert estimate >= q1 - 1e-9           # every direction's support bounds Q1 from above
    assert estimate == pytest.approx(q1, rel=0.01)


def test_more_edges_converge_from_below():
    positions, normals = _equator_triple()
    # (More than 32 edges on this symmetric set makes qhull merge for seconds.)
    values = [ferrari_canny(positions, normals, ORIGIN, RADIUS, edges=e) for e in (8, 16, 32)]
    assert values == sorted(values)            # the 8-gon lies inside the 16-gon inside the 32-gon
    assert values[0] == pytest.approx(values[-1], rel=0.05)
    assert values[1] == pytest.approx(values[2], rel=0.02)


def test_three_contacts_on_one_box_face_are_not_force_closure():
    normals = np.tile([0.0, 0.0, 1.0], (3, 1))
    positions = np.array([[0.01, 0.0, 0.03], [-0.01, 0.01, 0.03], [0.0, -0.01, 0.03]])
    assert ferrari_canny(positions, normals, ORIGIN, 0.052) == 0.0
    assert not force_closure_possible(positions[None], normals[None], ORIGIN, 0.052)[0]


def test_box_opposite_faces_and_side_is_force_closure():
    normals = np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0]])
    assert ferrari_canny(0.03 * normals, normals, ORIGIN, 0.052) > Q1_MIN


@pytest.mark.parametrize("case", ["two", "one", "none", "coincident", "zero_normal", "nan", "collinear"])
def test_degenerate_sets_give_zero_without_exception(case):
    positions, normals = _equator_triple()
    if case == "two":
        positions, normals = positions[:2], normals[:2]
    elif case == "one":
        positions, normals = positions[:1], normals[:1]
    elif case == "none":
        positions, normals = np.zeros((0, 3)), np.zeros((0, 3))
    elif case == "coincident":
        positions = np.tile(positions[0], (3, 1))
        normals = np.tile(normals[0], (3, 1))
    elif case == "zero_normal":
        normals = normals.copy()
        normals[1] = 0.0
    elif case == "nan":
        positions = positions.copy()
        positions[0, 0] = np.nan
    elif case == "collinear":
        # Three contacts on one line (the z axis through the centre): no torque about it.
        positions = np.array([[0, 0, -0.05], [0, 0, 0.0], [0, 0, 0.05]])
        normals = np.array([[0, 0, -1.0], [1.0, 0, 0], [0, 0, 1.0]])
    assert ferrari_canny(positions, normals, ORIGIN, RADIUS) == 0.0


def test_two_contact_hull_is_flat_and_qhull_would_raise():
    # The case the rank test exists for: qhull itself refuses it.
    positions, normals = _equator_triple()
    wrenches, _ = contact_wrenches(positions[None, :2], normals[None, :2], ORIGIN, RADIUS)
    assert np.linalg.matrix_rank(wrenches[0]) < 6
    with pytest.raises(QhullError):
        ConvexHull(wrenches[0])


def test_batch_matches_single_calls_and_shapes():
    rng = np.random.default_rng(4)
    directions = rng.normal(size=(30, 3, 3))
    directions /= np.linalg.norm(directions, axis=-1, keepdims=True)
    positions, normals = RADIUS * directions, directions
    batch = ferrari_canny_batch(positions, normals, ORIGIN, RADIUS)
    assert batch.shape == (30,)
    singles = [ferrari_canny(p, n, ORIGIN, RADIUS) for p, n in zip(positions, normals, strict=True)]
    np.testing.assert_allclose(batch, singles)
    assert 0 < np.count_nonzero(batch) < 30      # both verdicts occur
    assert np.all((batch == 0) | (batch >= Q1_MIN))


def test_precheck_is_necessary():
    """Where the pre-check says impossible, the hull (computed here directly) says so too."""
    rng = np.random.default_rng(5)
    directions = rng.normal(size=(200, 3, 3))
    directions /= np.linalg.norm(directions, axis=-1, keepdims=True)
    normals = directions + 0.8 * rng.normal(size=(200, 3, 3))
    normals /= np.linalg.norm(normals, axis=-1, keepdims=True)
    positions = RADIUS * directions
    possible = force_closure_possible(positions, normals, ORIGIN, RADIUS)
    assert possible.dtype == bool and possible.shape == (200,)
    wrenches, _ = contact_wrenches(positions, normals, ORIGIN, RADIUS)
    rejected = np.flatnonzero(~possible)
    assert len(rejected) > 10
    for index in rejected:
        try:
            offsets = ConvexHull(wrenches[index]).equations[:, -1]
        except QhullError:
            continue
        assert -offsets.max() < Q1_MIN
    q1 = ferrari_canny_batch(positions, normals, ORIGIN, RADIUS)
    assert np.all(q1[~possible] == 0)


def test_tangent_basis_is_orthonormal():
    rng = np.random.default_rng(6)
    normals = rng.normal(size=(20, 3, 3))
    normals /= np.linalg.norm(normals, axis=-1, keepdims=True)
    positions = rng.normal(size=(20, 3, 3))
    positions[0] = 0.0                                # coincident: falls back to axes
    t1, t2 = tangent_basis(positions, normals, ORIGIN)
    for a, b in [(t1, t1), (t2, t2)]:
        np.testing.assert_allclose(np.sum(a * b, axis=-1), 1.0, atol=1e-12)
    for a, b in [(t1, t2), (t1, normals), (t2, normals)]:
        np.testing.assert_allclose(np.sum(a * b, axis=-1), 0.0, atol=1e-12)


def test_bad_parameters_raise_input_error():
    positions, normals = _equator_triple()
    with pytest.raises(InputError, match="mu"):
        ferrari_canny(positions, normals, ORIGIN, RADIUS, mu=0.0)
    with pytest.raises(InputError, match="torque_scale"):
        ferrari_canny(positions, normals, ORIGIN, 0.0)
    with pytest.raises(InputError, match="edges"):
        ferrari_canny(positions, normals, ORIGIN, RADIUS, edges=2)
    with pytest.raises(InputError, match="center"):
        ferrari_canny(positions, normals, [0.0, 0.0], RADIUS)


unit_values = st.lists(st.floats(-1.0, 1.0, allow_nan=False), min_size=18, max_size=18)


@settings(max_examples=40, deadline=None)
@given(values=unit_values, rotvec=st.lists(st.floats(-3, 3), min_size=3, max_size=3),
       shift=st.lists(st.floats(-1, 1), min_size=3, max_size=3))
def test_q1_invariant_under_rigid_motion(values, rotvec, shift):
    positions, normals = _sphere_contacts(values)
    center = np.array([0.01, -0.02, 0.005])
    q1 = ferrari_canny(positions, normals, center, RADIUS)
    assume(q1 == 0.0 or q1 > 1e-4)                   # away from the Q1_MIN threshold
    rotation = Rotation.from_rotvec(rotvec).as_matrix()
    shift = np.asarray(shift)
    moved = ferrari_canny(positions @ rotation.T + shift, normals @ rotation.T,
                          rotation @ center + shift, RADIUS)
    assert moved == pytest.approx(q1, rel=1e-7, abs=1e-9)


@settings(max_examples=40, deadline=None)
@given(values=unit_values, mu_low=st.floats(0.05, 1.5), factor=st.floats(1.0, 3.0))
def test_q1_non_decreasing_in_friction(values, mu_low, factor):
    positions, normals = _sphere_contacts(values)
    low = ferrari_canny(positions, normals, ORIGIN, RADIUS, mu=mu_low)
    high = ferrari_canny(positions, normals, ORIGIN, RADIUS, mu=mu_low * factor)
    assert high >= low - 1e-9


@settings(max_examples=30, deadline=None)
@given(values=unit_values, scale=st.floats(0.01, 100.0))
def test_q1_unchanged_when_object_contacts_and_torque_scale_scale_together(values, scale):
    positions, normals = _sphere_contacts(values)
    center = np.array([0.003, 0.0, -0.004])
    q1 = ferrari_canny(positions, normals, center, RADIUS)
    assume(q1 == 0.0 or q1 > 1e-4)
    scaled = ferrari_canny(scale * positions, normals, scale * center, scale * RADIUS)
    assert scaled == pytest.approx(q1, rel=1e-7, abs=1e-9)


def test_edge_wrenches_have_unit_normal_component_and_scaled_torque():
    positions, normals = _equator_triple()
    center = np.array([0.0, 0.01, 0.02])
    mu, edges, scale = 0.7, 6, 0.08
    wrenches, valid = contact_wrenches(positions[None], normals[None], center, scale, mu=mu, edges=edges)
    assert valid[0] and wrenches.shape == (1, 3 * edges, 6)
    forces = wrenches[0, :, :3].reshape(3, edges, 3)
    torques = wrenches[0, :, 3:].reshape(3, edges, 3)
    along_normal = np.einsum("ked,kd->ke", forces, normals)
    np.testing.assert_allclose(along_normal, -1.0)                      # pushing inwards
    tangential = forces + normals[:, None, :]
    np.testing.assert_allclose(np.linalg.norm(tangential, axis=-1), mu)  # on the cone's rim
    np.testing.assert_allclose(tangential.sum(axis=1), 0.0, atol=1e-12)  # evenly spread ring
    lever = (positions - center)[:, None, :]
    np.testing.assert_allclose(torques, np.cross(lever, forces) / scale, atol=1e-12)


def test_precheck_passes_when_normals_cancel_exactly():
    # Opposite pairs whose outward normals sum to exactly zero: no degenerate probe.
    normals = np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0], [0, -1.0, 0]])
    positions = 0.03 * normals
    assert force_closure_possible(positions[None], normals[None], ORIGIN, 0.05)[0]
    assert ferrari_canny(positions, normals, ORIGIN, 0.05) > Q1_MIN
