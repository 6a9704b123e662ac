"""Street cross-section and streetscape parameters of the scene presets (radsim/scenario/presets.py)."""
from __future__ import annotations

import numpy as np
import pytest

from radsim.config import ConfigError
from radsim.scenario import make_scenario
from radsim.scenario.presets import StreetLayout, Streetscape


def _kinds(sc):
    return {k: int(np.sum(sc.objects.kind == k)) for k in np.unique(sc.objects.kind)}


def test_streetscape_additions_leave_the_rest_of_the_scene_in_place():
    """Setbacks, open lots, hedges, bollards and the road bounce are drawn from their own stream:
    switching them off changes those items only; the actors, parked cars and trees are identical."""
    bare = make_scenario("urban", 2, streetscape={"setback_m": [0, 0], "open_lot_fraction": 0.0,
                                                  "hedge_fraction": 0.0, "bollard_spacing_m": [0, 0],
                                                  "ground_bounce_loss_db": None})
    full = make_scenario("urban", 2)
    assert [(a.track_id, a.cls, a.size) for a in bare.actors] == [(a.track_id, a.cls, a.size) for a in full.actors]
    for kind in ("car", "tree", "pole", "bicycle"):
        assert _kinds(bare).get(kind) == _kinds(full).get(kind), kind
    assert _kinds(full)["hedge"] > 0 and _kinds(full)["bollard"] > 0 and "hedge" not in _kinds(bare)
    # the road as a reflector: one horizontal plane at z = 0 with its own loss
    ground = [p for p in full.planes if p.loss_db is not None]
    assert len(ground) == 1 and ground[0].loss_db == 24.0 and np.allclose(ground[0].normal, [0, 0, 1])
    assert len(bare.planes) == len(full.planes) - 1  # the facades move back, their number stays
    assert sum(p.loss_db is not None for p in bare.planes) == 0


def test_setbacks_and_open_lots_move_the_facades_back():
    """Facade faces lie at the facade offset plus the drawn setback (plus the backdrop distance
    for open lots): never nearer the street than the sidewalk's outer edge."""
    layout = StreetLayout(lanes_per_direction=1)
    sc = make_scenario("straight", 0)  # a straight route along +x from (-60, 0): the offset is |y|
    offsets = [abs(p.point[1]) for p in sc.planes if p.loss_db is None and abs(p.normal[1]) > 0.99]
    assert min(offsets) >= layout.facade_offset - 1e-9
    assert max(offsets) <= layout.facade_offset + 10.0 + 60.0 + 1e-9
    assert np.mean(np.array(offsets) > layout.facade_offset + 10.0 + 1e-9) > 0.2  # open lots: ~45 %


def test_bad_street_parameters_name_the_key():
    with pytest.raises(ConfigError, match=r"^streetscape\.setback_m: must be \(low, high\)"):
        make_scenario("urban", 0, streetscape={"setback_m": [3, 1]})
    with pytest.raises(ConfigError, match=r"^streetscape\.open_lot_fraction: must be in \[0, 1\]"):
        make_scenario("urban", 0, streetscape={"open_lot_fraction": 1.5})
    with pytest.raises(ConfigError, match=r"^street\.lane_widht: unknown key"):
        make_scenario("urban", 0, street={"lane_widht": 3.0})
    assert Streetscape.from_dict(Streetscape().to_dict()) == Streetscape()
