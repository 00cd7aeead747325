"""The comms model: seeded and deterministic, drops at the configured rate, exact latency, range gate."""

import math

import numpy as np
import pytest

from uav_geoloc_sim.comms import (
    MESSAGE_KINDS,
    CommsModel,
    delivery_mask,
    heard_by,
    heard_by_each,
    link_in_range,
)
from uav_geoloc_sim.scenario import CommsConfig

_P3 = np.array([[0.0, 0.0, -100.0], [300.0, 0.0, -100.0], [0.0, 400.0, -100.0]])


def _all_send(n, frame):
    return {kind: [(kind, i, frame) for i in range(n)] for kind in MESSAGE_KINDS}


def _run(cfg, n_frames, seed=3, n=3, positions=_P3, link_up=None):
    model = CommsModel(cfg, n, np.random.default_rng(seed))
    heard = [model.step(f, positions, _all_send(n, f), link_up) for f in range(n_frames)]
    return model, heard


def test_perfect_link_delivers_everything_at_once_and_never_to_the_sender():
    model, heard = _run(CommsConfig(), 5)
    for f, out in enumerate(heard):
        assert len(out) == len(MESSAGE_KINDS) * 3 * 2
        assert all(d.sent_frame == f and d.sender != d.receiver and d.payload == (d.kind, d.sender, f) for d in out)
    assert model.stats == {"sent": 90, "delivered": 90, "dropped": 0, "out_of_range": 0}
    by_kind = heard_by(heard[0], 2)
    assert set(by_kind) == set(MESSAGE_KINDS) and [d.sender for d in by_kind["nav"]] == [0, 1]
    each = heard_by_each(heard[0], 3)
    assert each == [heard_by(heard[0], k) for k in range(3)]
    assert heard_by_each(heard[0], 2) == each[:2] and heard_by(heard[0], 5) == heard_by(heard[0], -1) == {}


@pytest.mark.parametrize("latency", [0, 2])
def test_the_perfect_links_shortcut_delivers_what_the_masks_would(latency):
    """Unlimited range and no drop skip the masks: the deliveries, counts and draws of a range no pair exceeds."""
    out = []
    for cfg in (CommsConfig(latency_frames=latency), CommsConfig(range_m=1e7, latency_frames=latency)):
        model = CommsModel(cfg, 3, np.random.default_rng(4))
        sends = [dict(_all_send(3, f), nav=[f, None, f]) for f in range(6)]
        heard = [model.step(f, _P3, sends[f], np.array([True, f != 3, True]) if f >= 3 else None) for f in range(6)]
        out.append((heard, dict(model.stats), model.rng.random()))
    assert out[0] == out[1] and out[0][1]["delivered"] > 0


def test_deterministic_under_a_seed_and_independent_of_the_traffic():
    cfg = CommsConfig(drop_probability=0.3)
    _, a = _run(cfg, 50, seed=11)
    _, b = _run(cfg, 50, seed=11)
    _, c = _run(cfg, 50, seed=12)
    key = [[(d.kind, d.sender, d.receiver) for d in out] for out in a]
    assert key == [[(d.kind, d.sender, d.receiver) for d in out] for out in b]
    assert key != [[(d.kind, d.sender, d.receiver) for d in out] for out in c]
    # sending only nav: the nav messages that get through are exactly those of the full traffic
    model = CommsModel(cfg, 3, np.random.default_rng(11))
    only_nav = [model.step(f, _P3, {"nav": [f, f, f]}) for f in range(50)]
    assert [[(d.sender, d.receiver) for d in out] for out in only_nav] == \
        [[(d.sender, d.receiver) for d in out if d.kind == "nav"] for out in a]


@pytest.mark.parametrize("p", [0.1, 0.5, 0.9])
def test_drop_rate_matches_the_probability(p):
    n_frames = 4000
    model, _ = _run(CommsConfig(drop_probability=p), n_frames, seed=5)
    sent = model.stats["sent"]
    rate = model.stats["dropped"] / sent
    sigma = math.sqrt(p * (1 - p) / sent)  # binomial standard error, 72,000 messages
    assert abs(rate - p) < 5 * sigma
    assert model.stats["delivered"] + model.stats["dropped"] == sent


@pytest.mark.parametrize("latency", [0, 1, 7])
def test_latency_is_exact(latency):
    model, heard = _run(CommsConfig(latency_frames=latency), 20)
    for f, out in enumerate(heard):
        if f < latency:
            assert out == []
        else:
            assert len(out) == 18 and {d.sent_frame for d in out} == {f - latency}
    assert model.pending == 18 * latency


def test_range_gate_uses_the_distance_between_the_two_aircraft():
    # 0-1: 300 m, 0-2: 400 m, 1-2: 500 m
    gate = link_in_range(_P3, 450.0)
    assert gate.tolist() == [[False, True, True], [True, False, False], [True, False, False]]
    assert link_in_range(_P3, math.inf).sum() == 6
    assert link_in_range(_P3, 299.9).sum() == 0
    model, heard = _run(CommsConfig(range_m=450.0), 3)
    assert {(d.sender, d.receiver) for out in heard for d in out} == {(0, 1), (1, 0), (0, 2), (2, 0)}
    assert model.stats["out_of_range"] == 3 * 3 * 2


def test_a_radio_that_is_down_neither_sends_nor_hears():
    _, heard = _run(CommsConfig(), 2, link_up=np.array([True, False, True]))
    assert {(d.sender, d.receiver) for out in heard for d in out} == {(0, 2), (2, 0)}
    u = np.zeros((1, 2, 2))
    assert delivery_mask(np.array([[False, True], [True, False]]), u, 0.0).sum() == 2
    assert delivery_mask(np.array([[False, True], [True, False]]), u + 0.2, 0.5).sum() == 0


def test_misuse_is_refused():
    model = CommsModel(CommsConfig(), 2, np.random.default_rng(0))
    model.step(0, _P3[:2], {})
    with pytest.raises(ValueError, match="frames must increase"):
        model.step(0, _P3[:2], {})
    with pytest.raises(ValueError, match="unknown message kinds"):
        model.step(1, _P3[:2], {"video": [1, 2]})
    with pytest.raises(ValueError, match="one entry per aircraft"):
        model.step(2, _P3[:2], {"nav": [1]})
    with pytest.raises(ValueError, match="shape"):
        model.step(3, _P3, {})
    with pytest.raises(ValueError, match="at least one aircraft"):
        CommsModel(CommsConfig(), 0, np.random.default_rng(0))
