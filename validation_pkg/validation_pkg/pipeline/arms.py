"""
The pipeline's share of a scenario's further arms (``arms: [PSM1, PSM2]``).

For every PSM beyond PSM1 the pipeline starts one more kinematics node (``kinematics_node_
psm2``: the same executable and parameter file with ``psm_prefix: PSM2``, so it subscribes
``/PSM2/measured_js`` and publishes ``/PSM2/truth/*`` with the same care as PSM1's), and gives
the tracker the instrument list (``instruments: [PSM1, PSM2]``) with each further band's HSV
window when its colour is not the tracker's default for that arm. One-arm scenarios get
nothing from here: their nodes and parameters are as they always were.
"""
from __future__ import annotations

from typing import Callable, Sequence

from common_pkg.contract import DEFAULT_BAND_RGB, PSM
from sim_pkg.arms_config import DEFAULT_BANDS_RGB
from sim_pkg.scenario import Scenario

# band colour -> tracker band_* overrides ({} for the tracker's shipped green)
BandOverrides = Callable[[Sequence[float]], dict[str, object]]
BAND_KEYS = ('band_h_min', 'band_h_max', 'band_s_min', 'band_s_max', 'band_v_min', 'band_v_max')


def kinematics_node_name(arm: str) -> str:
    """Return the pipeline's name of an arm's kinematics node (``kinematics_node_psm2``)."""
    return f'kinematics_node_{arm.lower()}'


def other_arm_kinematics(scenario: Scenario) -> list[tuple[str, dict[str, object]]]:
    """Return (node name, overrides) of the kinematics node of every arm but PSM1."""
    return [(kinematics_node_name(arm), {'psm_prefix': arm}) for arm in scenario.arms
            if arm != PSM]


def tracker_overrides_for_arms(scenario: Scenario, band_overrides: BandOverrides,
                               green_window: dict[str, object]) -> dict[str, object]:
    """
    Return the tracker's instrument list and each further arm's band window.

    :param band_overrides: the HSV window of a band colour as flat ``band_*`` parameters
        (the pipeline's `tracker_overrides_for_band`; {} for the shipped green).
    :param green_window: the tracker's shipped ``band_*`` defaults (the green band's window),
        given to a further arm whose band is green.
    """
    if scenario.arms == (PSM,):
        return {}
    out: dict[str, object] = {'instruments': list(scenario.arms)}
    for arm in scenario.arms:
        rgb = scenario.band_rgb_of(arm)
        if arm == PSM or rgb == DEFAULT_BANDS_RGB[arm]:
            continue  # PSM1's window is the flat band_*; the tracker knows each arm's default
        window = green_window if rgb == DEFAULT_BAND_RGB else band_overrides(rgb)
        out.update({f'{arm}.{key}': window[key] for key in BAND_KEYS})
    return out
