"""The oracle of valid actions, region by region (ALGORITHM.md section 7)."""

from __future__ import annotations

import pytest

from choicelfd.envs import Action, collides, committed_side, valid_actions
from choicelfd.envs.domain import (
    AVOID_FAR,
    AVOID_NEAR,
    CLEARANCE,
    CONTACT_X,
    SAFE_CLEARANCE,
)

F, L, R = Action.F, Action.L, Action.R


def names(actions: frozenset[Action]) -> str:
    return "".join(a.name for a in sorted(actions))


@pytest.mark.parametrize("y", [-40.0, 0.0, 40.0])
@pytest.mark.parametrize("x", [AVOID_FAR + 1, 1400.0, 1600.0])
def test_far_away_only_forward(x: float, y: float) -> None:
    assert valid_actions((x, y)) == {F}


@pytest.mark.parametrize("x", [AVOID_NEAR, 750.0, AVOID_FAR])
def test_band_before_commitment_forward_or_either_side(x: float) -> None:
    assert valid_actions((x, 0.0)) == {F, L, R}


@pytest.mark.parametrize(("side", "expected"), [(L, "FL"), (R, "FR")])
def test_band_after_commitment_forward_or_that_side(side: Action, expected: str) -> None:
    y = 100.0 if side is L else -100.0
    assert names(valid_actions((800.0, y), side)) == expected
    # even if the robot drifted back across the centre line, the committed side is the only one
    assert names(valid_actions((800.0, -y), side)) == expected


@pytest.mark.parametrize("x", [150.0, 300.0, AVOID_NEAR - 1])
@pytest.mark.parametrize("y", [-40.0, 0.0, 40.0])
def test_close_in_front_left_or_right(x: float, y: float) -> None:
    assert valid_actions((x, y)) == {L, R}


def test_committed_close_with_room_that_side_or_forward() -> None:
    assert valid_actions((400.0, 100.0), L) == {F, L}
    assert valid_actions((400.0, -100.0), R) == {F, R}


def test_committed_close_without_room_only_that_side() -> None:
    # a forward step would end inside the contact zone (plus the forward margin)
    assert valid_actions((250.0, 150.0), L) == {L}
    assert valid_actions((0.0, -200.0), R) == {R}


@pytest.mark.parametrize("x", [1400.0, 800.0, 300.0, 0.0, -100.0])
@pytest.mark.parametrize("side", [L, R, None])
def test_clear_only_forward(x: float, side: Action | None) -> None:
    y = SAFE_CLEARANCE if side is not R else -SAFE_CLEARANCE
    assert valid_actions((x, y), side) == {F}
    assert valid_actions((x, y + (50 if y > 0 else -50)), side) == {F}  # wandering farther out


def test_past_the_post_only_forward() -> None:
    assert valid_actions((-CONTACT_X - 1, 0.0), L) == {F}


def test_never_empty_and_never_into_the_post() -> None:
    # committed left but now on the right beside the post: left would walk into it
    valid = valid_actions((0.0, -CLEARANCE - 10), L)
    assert valid and L not in valid and valid <= {F, R}


def test_reversal_is_invalid_once_committed() -> None:
    for x, y in [(800.0, 100.0), (400.0, 150.0), (200.0, 200.0)]:
        assert R not in valid_actions((x, y), L)
        assert L not in valid_actions((x, -y), R)


def test_collides() -> None:
    assert collides((0.0, 0.0))
    assert collides((CONTACT_X - 1, CLEARANCE - 1))
    assert not collides((CONTACT_X + 1, 0.0))
    assert not collides((0.0, CLEARANCE + 1))


def test_committed_side_is_first_sidestep() -> None:
    assert committed_side([]) is None
    assert committed_side([F, F]) is None
    assert committed_side([F, R, L, L]) is R
    assert committed_side([0, 1]) is L


@pytest.mark.parametrize("state", [(1.0,), (1.0, 2.0, 3.0), (float("nan"), 0.0), "ab"])
def test_bad_state_is_a_value_error(state: object) -> None:
    with pytest.raises(ValueError, match="state"):
        valid_actions(state)


def test_bad_side_is_a_value_error() -> None:
    with pytest.raises(ValueError, match="side must be"):
        valid_actions((0.0, 0.0), F)


def test_lenient_tolerance_is_one_extra_sidestep_away_from_the_post() -> None:
    from choicelfd.envs import tolerated_actions
    from choicelfd.envs.domain import SAFE_CLEARANCE, WANDER_MARGIN

    clear = (200.0, SAFE_CLEARANCE + 10.0)
    valid = valid_actions(clear, Action.L)
    assert valid == {Action.F}  # once clear only Forward is *valid* (OR does not count more)
    assert tolerated_actions(clear, valid) == {Action.F, Action.L}
    assert tolerated_actions((200.0, -SAFE_CLEARANCE - 10.0), valid) == {Action.F, Action.R}
    far = (200.0, SAFE_CLEARANCE + WANDER_MARGIN + 1.0)
    assert tolerated_actions(far, valid_actions(far, Action.L)) == {Action.F}
    # Before the robot is clear nothing more is tolerated than what is valid.
    band = (700.0, 0.0)
    assert tolerated_actions(band, valid_actions(band)) == valid_actions(band)
