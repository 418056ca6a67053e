"""What Guidance.step says of input it cannot plan from: a fleet or memory of other shapes, a NaN position."""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np
import pytest
from helpers import make_scenario

from musv.exceptions import MusvWarning
from musv.fleet import FleetState
from musv.guidance import Guidance

THREE = [(0.0, 0.0), (0.0, 10.0), (0.0, -10.0)]
FOUR = [*THREE, (5.0, 5.0)]


@pytest.fixture(scope="module")
def guidance():
    return Guidance.from_scenario(make_scenario(THREE, obstacles=[((50.0, 0.0), 5.0, 3.0)]))


def _fleet(positions):
    return FleetState.at_rest(np.array(positions, dtype=float))


@pytest.mark.parametrize("levels", [False, True])
def test_a_four_vessel_state_to_a_three_vessel_guidance_says_so(guidance, levels):
    memory = guidance.initial_memory(_fleet(THREE))
    with pytest.raises(ValueError, match="the fleet state has 4 vessels; this guidance was built for 3"):
        guidance.step(_fleet(FOUR), memory, levels=levels)


def test_initial_memory_of_a_four_vessel_state_says_so(guidance):
    with pytest.raises(ValueError, match="the fleet state has 4 vessels; this guidance was built for 3"):
        guidance.initial_memory(_fleet(FOUR))


def test_a_memory_of_another_fleet_says_so(guidance):
    other = Guidance.from_scenario(make_scenario(FOUR, obstacles=[((50.0, 0.0), 5.0, 3.0)]))
    memory = other.initial_memory(_fleet(FOUR))
    with pytest.raises(ValueError, match=r"the memory is shaped for another fleet or stack .*"
                                         r"for 3 vessels .* start from this guidance's initial_memory"):
        guidance.step(_fleet(THREE), memory)
    # a memory cut to the right number of vessels but not of this stack's slots
    good = guidance.initial_memory(_fleet(THREE))
    cut = replace(good, instance=good.instance[:, :3], onset=good.onset[:, :3])
    with pytest.raises(ValueError, match="the memory is shaped for another fleet or stack"):
        guidance.step(_fleet(THREE), cut)


def test_headings_of_the_wrong_length_say_so():
    with pytest.raises(ValueError,
                       match=r"headings must be one value or one per vessel \(3, from the positions\)"):
        FleetState(np.array(THREE), headings=[0.0, 0.0], speeds=0.0)


@pytest.mark.parametrize("levels", [False, True])
def test_a_nan_position_warns_naming_the_vessel(guidance, levels):
    positions = np.array(THREE)
    positions[1, 0] = np.nan
    memory = guidance.initial_memory(_fleet(THREE))
    with pytest.warns(MusvWarning, match=r"vessel 1 \(USV2\) at \(nan, 10\.0\) is not finite") as record:
        out, _ = guidance.step(_fleet(positions), memory, levels=levels)
    assert len(record) == 1 and "vessel 0 " not in str(record[0].message)
    # What happens: the formation's centre is the vessels' mean, so it is NaN,
    # and so is every vessel's plan, not only that of the vessel with no position.
    assert np.isnan(out.velocity).all()


def test_two_non_finite_positions_are_both_named(guidance):
    positions = np.array(THREE)
    positions[0, 1], positions[2, 0] = np.inf, np.nan
    memory = guidance.initial_memory(_fleet(THREE))
    with pytest.warns(MusvWarning,
                      match=r"vessel 0 \(USV1\) at \(0\.0, inf\), vessel 2 \(USV3\) at \(nan, -10\.0\)"):
        guidance.step(_fleet(positions), memory)


def test_finite_positions_do_not_warn(guidance):
    fleet = _fleet(THREE)
    memory = guidance.initial_memory(fleet)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for _ in range(3):
            out, memory = guidance.step(fleet, memory)
    assert np.isfinite(out.velocity).all()
