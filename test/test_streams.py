"""Random streams of a team: adding aircraft moves none of the targets', the cue's or UAV 0's numbers."""

import numpy as np
import pytest

from uav_geoloc_sim.streams import (
    COMPONENTS,
    TEAM_COMPONENTS,
    UAV_COMPONENTS,
    make_streams,
    make_team_streams,
    make_uav_streams,
)

_DRAWS = 64


def _numbers(streams):
    return {name: g.random(_DRAWS) for name, g in streams.items()}


@pytest.mark.parametrize("seed,run", [(0, 0), (1, 0), (7, 3), (2**32 - 1, 999)])
def test_team_streams_leave_the_single_uav_numbers_bit_identical(seed, run):
    solo = _numbers(make_streams(seed, run))
    for n in (1, 2, 3, 5):
        shared, per_uav = make_team_streams(seed, run, n)
        got = {**_numbers(shared), **_numbers(per_uav[0])}
        for name in COMPONENTS:
            np.testing.assert_array_equal(got[name], solo[name])  # bit-identical, not close
        assert set(shared) == {"targets", "cue", *TEAM_COMPONENTS}
        assert all(set(u) == set(UAV_COMPONENTS) for u in per_uav) and len(per_uav) == n


def test_aircraft_streams_do_not_depend_on_the_team_size_and_are_distinct():
    three = [_numbers(u) for u in make_team_streams(5, 2, 3)[1]]
    five = [_numbers(u) for u in make_team_streams(5, 2, 5)[1]]
    for k in range(3):
        for name in UAV_COMPONENTS:
            np.testing.assert_array_equal(three[k][name], five[k][name])
            np.testing.assert_array_equal(five[k][name], make_uav_streams(5, 2, k)[name].random(_DRAWS))
    # every stream of the team differs from every other (no two aircraft share numbers)
    shared = _numbers(make_team_streams(5, 2, 5)[0])
    rows = [v for u in five for v in u.values()] + list(shared.values())
    first = {r[0] for r in rows}
    assert len(first) == len(rows)


def test_team_streams_depend_on_seed_and_run():
    a = make_uav_streams(1, 0, 1)["pixels"].random(4)
    assert not np.array_equal(a, make_uav_streams(2, 0, 1)["pixels"].random(4))
    assert not np.array_equal(a, make_uav_streams(1, 1, 1)["pixels"].random(4))
    assert not np.array_equal(make_team_streams(1, 0, 2)[0]["comms"].random(4),
                              make_team_streams(1, 1, 2)[0]["comms"].random(4))


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="non-negative"):
        make_uav_streams(1, 0, -1)
    with pytest.raises(ValueError, match="at least one aircraft"):
        make_team_streams(1, 0, 0)
    with pytest.raises(ValueError, match="seed and run"):
        make_team_streams(-1, 0, 2)
