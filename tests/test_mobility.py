"""UAV moves (C15 speed limit, area bounds) and the C14 separation indicator."""


import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from hypothesis.extra.numpy import arrays

from thz_uav.mobility import limit_move_m, move_uavs_m, scale_move_m, norm_xy, pairwise_distance_m, too_close

MAX_STEP = 20.0   # V_max τ = 20 m/s · 1 s
AREA = 500.0


# --------------------------------------------------------------------------- limit_move_m

def test_long_move_is_capped_keeping_direction():
    # (30, 40) has norm 50 > 20: scaled by 20/50 to (12, 16)
    np.testing.assert_allclose(limit_move_m([30.0, 40.0], MAX_STEP), [12.0, 16.0], rtol=1e-15)
    np.testing.assert_allclose(limit_move_m([-100.0, 0.0], MAX_STEP), [-20.0, 0.0], rtol=1e-15)


def test_small_moves_unchanged():
    for move in ([3.0, 4.0], [0.0, 0.0], [-12.0, 16.0], [20.0, 0.0]):  # norms 5, 0, 20, 20
        np.testing.assert_array_equal(limit_move_m(move, MAX_STEP), move)


def test_limit_batched():
    moves = np.array([[[30.0, 40.0], [1.0, 1.0]], [[0.0, 0.0], [0.0, -25.0]]])  # [2, 2, 2]
    out = limit_move_m(moves, MAX_STEP)
    np.testing.assert_allclose(out, [[[12.0, 16.0], [1.0, 1.0]], [[0.0, 0.0], [0.0, -20.0]]], rtol=1e-15)


def test_scale_move_sets_the_length_keeping_direction():
    # (3, 4) has norm 5: to length 10 is (6, 8); (−30, 40), norm 50: (−6, 8); zero stays zero
    out = scale_move_m([[3.0, 4.0], [-30.0, 40.0], [0.0, 0.0]], 10.0)
    np.testing.assert_allclose(out, [[6.0, 8.0], [-6.0, 8.0], [0.0, 0.0]], rtol=1e-15)


moves = arrays(np.float64, (4, 2), elements=st.floats(-1e6, 1e6))


@settings(deadline=None)
@given(moves, st.floats(0.1, 100.0))
def test_limit_caps_norm_and_keeps_direction(move, max_step):
    out = limit_move_m(move, max_step)
    n_in = np.linalg.norm(move, axis=-1)
    n_out = np.linalg.norm(out, axis=-1)
    assert np.all(n_out <= max_step * (1 + 1e-12))
    np.testing.assert_allclose(n_out, np.minimum(n_in, max_step), rtol=1e-12, atol=1e-300)
    # same direction: zero cross product, non-negative dot product
    cross = move[:, 0] * out[:, 1] - move[:, 1] * out[:, 0]
    assert np.all(np.abs(cross) <= 1e-9 * n_in * np.maximum(n_out, 1e-300) + 1e-300)
    assert np.all(np.sum(move * out, axis=-1) >= 0)


# --------------------------------------------------------------------------- move_uavs_m

def test_move_hand_cases():
    xy = np.array([[100.0, 100.0], [490.0, 250.0], [5.0, 5.0]])
    move = np.array([[3.0, 4.0], [30.0, 0.0], [-30.0, -40.0]])
    new, travelled = move_uavs_m(xy, move, MAX_STEP, AREA)
    # UAV 0: inside, (103, 104), 5 m. UAV 1: capped to +20 then clipped at 500: moved 10 m.
    # UAV 2: capped to (−12, −16) ⇒ (−7, −11) ⇒ clipped to (0, 0): moved sqrt(25 + 25) m.
    np.testing.assert_allclose(new, [[103.0, 104.0], [500.0, 250.0], [0.0, 0.0]])
    np.testing.assert_allclose(travelled, [5.0, 10.0, math.sqrt(50.0)])


def test_move_accepts_lists():
    new, travelled = move_uavs_m([[0.0, 0.0]], [[6.0, 8.0]], MAX_STEP, AREA)
    np.testing.assert_allclose(new, [[6.0, 8.0]])
    np.testing.assert_allclose(travelled, [10.0])


positions = arrays(np.float64, (3, 2), elements=st.floats(0.0, AREA))
requests = arrays(np.float64, (3, 2), elements=st.floats(-1e4, 1e4))


@settings(deadline=None)
@given(positions, requests)
def test_move_stays_inside_and_travels_at_most_max_step(xy, move):
    new, travelled = move_uavs_m(xy, move, MAX_STEP, AREA)
    assert new.shape == xy.shape and travelled.shape == (3,)
    assert np.all((new >= 0.0) & (new <= AREA))
    assert np.all(travelled >= 0.0)
    assert np.all(travelled <= MAX_STEP * (1 + 1e-12))
    np.testing.assert_allclose(travelled, np.linalg.norm(new - xy, axis=-1), rtol=1e-12)


@settings(deadline=None)
@given(arrays(np.float64, (3, 2), elements=st.floats(MAX_STEP, AREA - MAX_STEP)),
       arrays(np.float64, (3, 2), elements=st.floats(-10.0, 10.0)))
def test_small_moves_away_from_walls_are_exact(xy, move):
    # ‖move‖ ≤ 10√2 < 20 and at least 20 m from every wall: neither the cap nor the clip acts
    new, travelled = move_uavs_m(xy, move, MAX_STEP, AREA)
    np.testing.assert_allclose(new, xy + move, rtol=0, atol=1e-12)
    np.testing.assert_allclose(travelled, np.linalg.norm(move, axis=-1), rtol=1e-9, atol=1e-12)


# --------------------------------------------------------------------------- separation

def test_pairwise_distance_hand_case():
    xy = np.array([[0.0, 0.0], [3.0, 4.0], [0.0, 10.0]])
    d = pairwise_distance_m(xy)
    np.testing.assert_allclose(d, [[0.0, 5.0, 10.0], [5.0, 0.0, math.sqrt(9 + 36)], [10.0, math.sqrt(45), 0.0]])


def test_too_close_hand_cases():
    # UAVs 0 and 1 are 10 m apart (< L_min = 20): both flagged; UAV 2 is ~300 m away
    xy = np.array([[100.0, 100.0], [110.0, 100.0], [400.0, 300.0]])
    np.testing.assert_array_equal(too_close(xy, 20.0), [True, True, False])
    # exactly L_min apart is not "closer than L_min"
    np.testing.assert_array_equal(too_close(np.array([[0.0, 0.0], [20.0, 0.0]]), 20.0), [False, False])
    # a single UAV is never too close (its own zero distance does not count)
    np.testing.assert_array_equal(too_close(np.array([[5.0, 5.0]]), 20.0), [False])
    # co-located UAVs are
    np.testing.assert_array_equal(too_close(np.array([[5.0, 5.0], [5.0, 5.0]]), 20.0), [True, True])


def test_too_close_batched():
    xy = np.array([[[0.0, 0.0], [10.0, 0.0], [300.0, 0.0]],
                   [[0.0, 0.0], [100.0, 0.0], [200.0, 0.0]]])  # [2, V=3, 2]
    np.testing.assert_array_equal(too_close(xy, 20.0), [[True, True, False], [False, False, False]])


@settings(deadline=None)
@given(arrays(np.float64, (4, 2), elements=st.floats(0.0, 100.0)), st.floats(0.0, 60.0))
def test_too_close_invariants(xy, l_min):
    flags = too_close(xy, l_min)
    # brute force over pairs
    want = [any(math.dist(xy[i], xy[j]) < l_min for j in range(4) if j != i) for i in range(4)]
    # math.dist and the module may round differently by an ulp at the boundary: skip exact ties
    gaps = [abs(math.dist(xy[i], xy[j]) - l_min) for i in range(4) for j in range(4) if i != j]
    if min(gaps) > 1e-9:
        np.testing.assert_array_equal(flags, want)
    # symmetric: a flagged UAV always has a flagged partner closer than L_min (so never exactly one flag)
    d = pairwise_distance_m(xy)
    for i in np.flatnonzero(flags):
        assert any(flags[j] and d[i, j] < l_min for j in range(4) if j != i)
    assert flags.sum() != 1
    if l_min == 0.0:
        assert not flags.any()


# --------------------------------------------------------------------------- norm_xy

def test_norm_xy_by_hand_and_against_numpy():
    assert norm_xy([3.0, 4.0]) == 5.0
    assert norm_xy([0.0, -2.0]) == 2.0
    xy = np.random.default_rng(0).normal(0.0, 1e3, (4, 3, 5, 2))
    np.testing.assert_allclose(norm_xy(xy), np.linalg.norm(xy, axis=-1), rtol=1e-15)
    assert norm_xy(xy).shape == (4, 3, 5)
