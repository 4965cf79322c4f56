"""The exact polygon method of Q1 equals the qhull definition on random and real contact sets."""

import numpy as np
import pytest

from gmctl.grasp.polygon_q1 import exact_q1_rows, polygon_parts, polygon_q1
from gmctl.grasp.quality import contact_wrenches, ferrari_canny, ferrari_canny_batch, force_closure_possible, hull_q1
from gmctl.objects import load_object, surface_points


def _qhull_reference(positions, normals, center, scale, mu, edges):
    """Q1 the old way: the necessary condition, then qhull's facet offsets per set."""
    wrenches, _ = contact_wrenches(positions, normals, center, scale, mu, edges)
    possible = force_closure_possible(positions, normals, center, scale, mu, edges)
    return np.array([hull_q1(w) if ok else 0.0 for w, ok in zip(wrenches, possible, strict=True)]), wrenches, possible


def _random_sets(count, seed):
    """Half spread around a sphere with tilted normals (mostly force closure), half arbitrary."""
    rng = np.random.default_rng(seed)
    angles = 2 * np.pi * np.arange(3) / 3 + rng.uniform(-0.6, 0.6, size=(count, 3))
    directions = np.stack([np.cos(angles), np.sin(angles), rng.uniform(-0.5, 0.5, (count, 3))], axis=-1)
    directions /= np.linalg.norm(directions, axis=-1, keepdims=True)
    positions = 0.05 * directions * rng.uniform(0.7, 1.3, (count, 3, 1))
    normals = directions + 0.25 * rng.normal(size=directions.shape)
    half = count // 2
    positions[half:] = 0.05 * rng.normal(size=(count - half, 3, 3))
    normals[half:] = rng.normal(size=(count - half, 3, 3))
    return positions, normals / np.linalg.norm(normals, axis=-1, keepdims=True)


@pytest.mark.parametrize("mu, edges", [(1.0, 8), (0.5, 6), (0.4, 5), (0.8, 4)])
def test_equals_qhull_on_random_contact_sets(mu, edges):
    positions, normals = _random_sets(600, seed=edges)
    reference, wrenches, possible = _qhull_reference(positions, normals, np.zeros(3), 0.08, mu, edges)
    assert np.sum(reference > 0) >= 20  # the comparison covers many force-closure sets
    exact, needs_hull = exact_q1_rows(wrenches[possible], edges)
    decided = ~needs_hull
    assert decided.mean() > 0.95
    np.testing.assert_allclose(exact[decided], reference[possible][decided], rtol=0, atol=1e-9)
    # the public functions, fallback included, give the qhull values on every set
    np.testing.assert_allclose(ferrari_canny_batch(positions, normals, np.zeros(3), 0.08, mu, edges),
                               reference, rtol=0, atol=1e-9)


@pytest.mark.parametrize("name", ["box", "rivella", "jug", "toblerone"])
def test_equals_qhull_on_surface_contacts(name):
    obj = load_object(name)
    points, point_normals = surface_points(obj, 300, seed=2)
    triples = np.random.default_rng(3).integers(0, len(points), size=(400, 3))
    positions, normals = points[triples], point_normals[triples]
    reference, _, _ = _qhull_reference(positions, normals, obj.center_mass, obj.torque_scale, 1.0, 8)
    got = ferrari_canny_batch(positions, normals, obj.center_mass, obj.torque_scale)
    np.testing.assert_allclose(got, reference, rtol=0, atol=1e-9)
    for k in range(0, 400, 97):
        assert ferrari_canny(positions[k], normals[k], obj.center_mass, obj.torque_scale) == pytest.approx(
            reference[k], abs=1e-9)


def test_two_contacts_on_one_face_are_left_to_qhull():
    # two fingers on the +x face of a box, the thumb on the -x face: the tangent wrenches of the
    # two coplanar contacts are dependent, so the polygon method cannot decide; qhull does
    positions = np.array([[[0.025, 0.02, 0.01], [-0.025, 0.0, 0.0], [0.025, -0.02, -0.01]]])
    normals = np.array([[[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]]])
    wrenches, _ = contact_wrenches(positions, normals, np.zeros(3), 0.08)
    _, needs_hull = polygon_q1(*polygon_parts(wrenches, 8), 8)
    assert needs_hull[0]
    q1 = ferrari_canny(positions[0], normals[0], np.zeros(3), 0.08)
    assert q1 == pytest.approx(hull_q1(wrenches[0]), abs=1e-12) and q1 > 0


def test_rows_left_to_qhull_do_not_change_the_others():
    # singular rows (two contacts on one face) among regular ones: the regular rows get the values
    # they get alone, bit for bit, the singular ones are left to qhull
    coplanar = (np.array([[0.025, 0.02, 0.01], [-0.025, 0.0, 0.0], [0.025, -0.02, -0.01]]),
                np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]]))
    positions, normals = _random_sets(40, seed=3)
    singular = np.array([3, 4, 17, 39])
    positions[singular], normals[singular] = coplanar
    wrenches, _ = contact_wrenches(positions, normals, np.zeros(3), 0.08)
    q1, needs_hull = polygon_q1(*polygon_parts(wrenches, 8), 8)
    regular = np.setdiff1d(np.arange(40), singular)
    alone, alone_needs = polygon_q1(*polygon_parts(wrenches[regular], 8), 8)
    assert needs_hull[singular].all() and np.array_equal(q1[singular], np.zeros(4))
    assert np.array_equal(needs_hull[regular], alone_needs) and np.array_equal(q1[regular], alone)
    everything_singular = polygon_q1(*polygon_parts(wrenches[singular], 8), 8)
    assert everything_singular[1].all() and not everything_singular[0].any()


def test_origin_outside_the_hull_gives_zero():
    # contacts on the upper cap of a sphere: every force pushes down, they cannot cancel
    rng = np.random.default_rng(4)
    directions = np.array([[0.3, 0.1, 1.0], [-0.2, 0.35, 1.0], [-0.1, -0.4, 0.8]]) + 0.05 * rng.normal(size=(3, 3))
    directions /= np.linalg.norm(directions, axis=-1, keepdims=True)
    wrenches, _ = contact_wrenches(0.05 * directions[None], directions[None], np.zeros(3), 0.08)
    q1, needs_hull = polygon_q1(*polygon_parts(wrenches, 8), 8)
    assert not needs_hull[0] and q1[0] == 0.0
    assert hull_q1(wrenches[0]) == 0.0


def test_the_kernel_compiles_without_a_place_for_numbas_cache():
    """Where numba finds no writable cache location it refuses ``cache=True`` at decoration (a
    function from ``exec`` has no file at all): ``gmctl.compiled`` then compiles per process."""
    import numba

    from gmctl.compiled import compiled as _compiled

    namespace: dict = {}
    exec("def twice(x):\n    return 2 * x\n", namespace)
    with pytest.raises(RuntimeError, match="cannot cache"):
        numba.njit(cache=True)(namespace["twice"])
    assert _compiled(namespace["twice"])(21) == 42
