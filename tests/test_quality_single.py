"""The single-set Q1 path (``ferrari_canny`` on three contacts) equals the batch and qhull on all kinds of sets."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gmctl.grasp.polygon_q1 import polygon_parts, polygon_q1, polygon_q1_one
from gmctl.grasp.quality import contact_wrenches, ferrari_canny, ferrari_canny_batch, force_closure_possible, hull_q1
from gmctl.tolerances import Q1_MIN

CENTER = np.array([0.004, -0.003, 0.002])
SCALE = 0.07
KIND = 40  # sets of each kind in _mixed_sets


def _sphere_sets(rng, count, tilt):
    """Contacts spread around a sphere (radius 0.05 +- 30 %) with normals tilted by ``tilt``."""
    angles = 2 * np.pi * np.arange(3) / 3 + rng.uniform(-0.8, 0.8, size=(count, 3))
    directions = np.stack([np.cos(angles), np.sin(angles), rng.uniform(-0.6, 0.6, (count, 3))], axis=-1)
    directions /= np.linalg.norm(directions, axis=-1, keepdims=True)
    normals = directions + tilt * rng.normal(size=directions.shape)
    return 0.05 * directions * rng.uniform(0.7, 1.3, (count, 3, 1)), normals


def _mixed_sets(seed, count=KIND):
    """(positions, normals), each (N, 3, 3): force closure and not, and the degenerate kinds."""
    rng = np.random.default_rng(seed)
    kinds = []
    kinds.append(_sphere_sets(rng, count, 0.25))                        # mostly force closure
    kinds.append(_sphere_sets(rng, count, 1.0))                         # often not
    kinds.append((0.05 * rng.normal(size=(count, 3, 3)), rng.normal(size=(count, 3, 3))))   # arbitrary
    positions, normals = _sphere_sets(rng, count, 0.25)
    normals *= rng.uniform(0.2, 5.0, (count, 3, 1))                     # normals not of unit length
    kinds.append((positions, normals))
    # box faces: two or three contacts on one face (coplanar, dependent tangent wrenches)
    half = np.array([0.03, 0.02, 0.04])
    axis = rng.integers(0, 3, count)
    for same_face in (2, 3):
        positions = rng.uniform(-1, 1, (count, 3, 3)) * half
        normals = np.zeros((count, 3, 3))
        rows = np.arange(count)
        for contact in range(3):
            sign = 1.0 if contact < same_face else -1.0
            positions[rows, contact, axis] = sign * half[axis]
            normals[rows, contact, axis] = sign
        kinds.append((positions, normals))
    # all three contacts in the plane z = 0 with normals in it (some force closure, flat torques)
    positions, normals = _sphere_sets(rng, count, 0.25)
    positions[..., 2] = 0.0
    normals[..., 2] = 0.0
    kinds.append((positions, normals))
    # degenerate: a zero or tiny normal, coincident contacts, collinear contacts, non-finite input
    positions, normals = _sphere_sets(rng, count, 0.25)
    normals[: count // 2, 1] = 0.0
    normals[count // 2:, 2] *= 1e-12
    kinds.append((positions, normals))
    positions, normals = _sphere_sets(rng, count, 0.25)
    positions[:, 1] = positions[:, 0]
    positions[: count // 2, 2] = positions[: count // 2, 0]
    kinds.append((positions, normals))
    positions, normals = _sphere_sets(rng, count, 0.25)
    positions[:] = np.linspace(-0.05, 0.05, 3)[None, :, None] * rng.normal(size=(count, 1, 3))
    kinds.append((positions, normals))
    positions, normals = _sphere_sets(rng, count, 0.25)
    bad = rng.integers(0, 3, (count, 2))
    positions[np.arange(0, count, 2), bad[::2, 0], bad[::2, 1]] = np.nan
    normals[np.arange(1, count, 2), bad[1::2, 0], bad[1::2, 1]] = np.inf
    kinds.append((positions, normals))
    return np.concatenate([k[0] for k in kinds]), np.concatenate([k[1] for k in kinds])


def _qhull_reference(positions, normals, mu, edges):
    """Q1 the original way: the necessary condition, then qhull's facet offsets per set."""
    wrenches, _ = contact_wrenches(positions, normals, CENTER, SCALE, mu, edges)
    possible = force_closure_possible(positions, normals, CENTER, SCALE, mu, edges)
    return np.array([hull_q1(w) if ok else 0.0 for w, ok in zip(wrenches, possible, strict=True)])


def _assert_same_q1(got, expected):
    """Equal to 1e-9 relative; zero exactly where the other is zero (no force closure)."""
    np.testing.assert_array_equal(got == 0.0, expected == 0.0)
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=0)


@pytest.mark.parametrize("mu, edges", [(1.0, 8), (0.5, 6), (0.3, 4), (1.7, 5), (0.8, 10)])
def test_single_call_equals_batch_and_qhull_on_mixed_sets(mu, edges):
    positions, normals = _mixed_sets(seed=edges)
    single = np.array([ferrari_canny(p, n, CENTER, SCALE, mu, edges) for p, n in zip(positions, normals, strict=True)])
    batch = ferrari_canny_batch(positions, normals, CENTER, SCALE, mu, edges)
    reference = _qhull_reference(positions, normals, mu, edges)
    _assert_same_q1(single, batch)
    _assert_same_q1(single, reference)
    # the comparison covers both verdicts, and every degenerate kind gives 0
    assert np.sum(single > 0) >= KIND and np.sum(single == 0) >= 5 * KIND
    assert np.all((single == 0) | (single >= Q1_MIN))
    assert np.all(single[-4 * KIND:] == 0.0)                      # zero normal .. non-finite kinds
    assert np.all(single[5 * KIND: 6 * KIND] == 0.0)                # three contacts on one face
    assert np.any(single[4 * KIND: 5 * KIND] > 0)                   # two on one face: qhull decides


finite_values = st.floats(-1.0, 1.0, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(values=st.lists(finite_values, min_size=18, max_size=18), mu=st.floats(0.1, 3.0),
       edges=st.integers(3, 10))
def test_single_call_equals_batch_on_arbitrary_triples(values, mu, edges):
    data = np.asarray(values).reshape(2, 3, 3)
    positions, normals = 0.05 * data[0], data[1]
    single = ferrari_canny(positions, normals, CENTER, SCALE, mu, edges)
    batch = ferrari_canny_batch(positions[None], normals[None], CENTER, SCALE, mu, edges)[0]
    reference = _qhull_reference(positions[None], normals[None], mu, edges)[0]
    for other in (batch, reference):
        assert (single == 0.0) == (other == 0.0)
        assert single == pytest.approx(other, rel=1e-9, abs=0)


@pytest.mark.parametrize("edges", [4, 8, 11])
def test_polygon_q1_one_equals_the_vectorised_method(edges):
    positions, normals = _mixed_sets(seed=20 + edges)
    keep = np.all(np.isfinite(positions), axis=(1, 2)) & np.all(np.isfinite(normals), axis=(1, 2))
    wrenches, _ = contact_wrenches(positions[keep], normals[keep], CENTER, SCALE, 0.9, edges)
    origins, spans = polygon_parts(wrenches, edges)
    q1, needs_hull = polygon_q1(origins, spans, edges)
    tangent_wrenches = spans.transpose(0, 1, 3, 2).reshape(-1, 6, 6)
    single = [polygon_q1_one(o, g, edges) for o, g in zip(origins, tangent_wrenches, strict=True)]
    np.testing.assert_array_equal([s[1] for s in single], needs_hull)
    assert 0 < needs_hull.sum() < len(needs_hull)               # both kinds of rows occur
    decided = ~needs_hull
    np.testing.assert_allclose(np.array([s[0] for s in single])[decided], q1[decided], rtol=1e-9, atol=1e-15)
    assert np.sum(q1[decided] > 0) >= 50


def test_polygon_method_alone_decides_what_the_skipped_precheck_would():
    """The single-set path skips the pre-check; check the two claims that make it safe."""
    positions, normals = _mixed_sets(seed=31, count=60)
    keep = np.all(np.isfinite(positions), axis=(1, 2)) & np.all(np.isfinite(normals), axis=(1, 2))
    positions, normals = positions[keep], normals[keep]
    wrenches, valid = contact_wrenches(positions, normals, CENTER, SCALE)
    possible = force_closure_possible(positions, normals, CENTER, SCALE)
    origins, spans = polygon_parts(wrenches, 8)
    tangent_wrenches = spans.transpose(0, 1, 3, 2).reshape(-1, 6, 6)
    single = [polygon_q1_one(o, g, 8) for o, g in zip(origins, tangent_wrenches, strict=True)]
    q1 = np.array([s[0] for s in single])
    needs_hull = np.array([s[1] for s in single])
    singular = np.linalg.svd(wrenches, compute_uv=False)
    flat = valid & (singular[:, -1] <= 1e-9 * singular[:, 0])
    assert flat.sum() >= 50
    # rank below 6: G (the tangent wrenches, a subset of their span) is singular, left to qhull
    assert np.all(needs_hull[flat])
    # the probes separate the origin: the polygon method says 0 (or leaves the set to qhull)
    separated = valid & ~flat & ~possible
    assert separated.sum() >= 50
    assert np.all((q1[separated] < Q1_MIN) | needs_hull[separated])
