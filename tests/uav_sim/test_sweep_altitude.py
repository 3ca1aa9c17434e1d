"""The default sweep is planned to find the weakest fire of `comets evaluate`'s distribution."""

from __future__ import annotations

from uav_sim.control_config import ControlCentreConfig
from uav_sim.firesensor import FireSensorModel, pass_reading
from uav_sim.randomize import INTENSITY_RANGE
from uav_sim.scenario import load_scenario
from uav_sim.scenario_file import SearchTable

# room for the flicker (30 % relative std) and the noise: a fire read at 1.3 thresholds
# clears the threshold on most readings of the pass
MARGIN = 1.3


def test_weakest_fire_is_read_from_the_default_sweep_within_two_passes() -> None:
    lousa = load_scenario("lousa")
    model = FireSensorModel()
    weakest = INTENSITY_RANGE[0] * lousa.fires[0].intensity
    altitude, spacing = lousa.search_altitude, lousa.search_spacing
    # a staggered pair of passes (stagger 0.5) puts every point within a quarter spacing of a leg
    assert lousa.patrol_stagger == 0.5
    near = pass_reading(model, altitude, spacing / 4, weakest)
    assert near > MARGIN * model.threshold
    # the old 40 m sweep could not read that fire even straight under its leg
    assert pass_reading(model, 40.0, 0.0, weakest) < model.threshold


def test_every_default_sweep_altitude_agrees() -> None:
    lousa = load_scenario("lousa")
    assert SearchTable().altitude == ControlCentreConfig().search_altitude == lousa.search_altitude
    assert SearchTable().spacing == ControlCentreConfig().search_spacing == lousa.search_spacing
