"""
The scenario keys of the arms: which PSMs are present and each instrument's band colour.

No ROS, no MuJoCo here. ``arms`` lists the PSMs in the scene (default ``[PSM1]``; PSM1 is
always there, PSM2 is the second instrument); ``instruments`` gives per arm its band colour
(``instruments: {PSM2: {band_rgb: [r, g, b]}}``); PSM1's colour may also come from the
one-arm key ``instrument.band_rgb`` (not both). Strict like every scenario key: an unknown
arm, a duplicate, an instrument of an absent arm or a bad colour is one error naming the key
and the file.
"""
from __future__ import annotations

from typing import Any

from common_pkg.contract import DEFAULT_BAND_RGB, DEFAULT_BAND_RGB_PSM2, PSM, PSM2
from sim_pkg.errors import ScenarioError
from sim_pkg.scene_config import mapping, vector

KNOWN_ARMS = (PSM, PSM2)
DEFAULT_ARMS = (PSM,)
DEFAULT_BANDS_RGB: dict[str, tuple[float, float, float]] = {PSM: DEFAULT_BAND_RGB,
                                                            PSM2: DEFAULT_BAND_RGB_PSM2}
INSTRUMENT_KEYS = {'band_rgb'}


def parse_arms(raw: Any, where: str) -> tuple[str, ...]:
    """Return the arms of a scenario's ``arms`` key, in the order of ``KNOWN_ARMS``."""
    if raw is None:
        return DEFAULT_ARMS
    if not isinstance(raw, list) or not raw or not all(isinstance(a, str) for a in raw):
        raise ScenarioError(f'{where}: arms must be a non-empty list of arm names '
                            f'({", ".join(KNOWN_ARMS)}), got {raw!r}')
    unknown = [a for a in raw if a not in KNOWN_ARMS]
    if unknown:
        raise ScenarioError(f'{where}: arms: unknown arm {unknown[0]!r} (known: '
                            f'{", ".join(KNOWN_ARMS)})')
    if len(set(raw)) != len(raw):
        raise ScenarioError(f'{where}: arms lists an arm twice: {raw!r}')
    if PSM not in raw:
        raise ScenarioError(f'{where}: arms must include {PSM} (the reference instrument), '
                            f'got {raw!r}')
    return tuple(a for a in KNOWN_ARMS if a in raw)


def parse_instruments(raw: Any, arms: tuple[str, ...], psm1_band_rgb: Any,
                      where: str) -> dict[str, tuple[float, float, float]]:
    """
    Return the band colour of every present arm (defaults: ``DEFAULT_BANDS_RGB``).

    :param psm1_band_rgb: the one-arm key ``instrument.band_rgb`` (None: not given).
    """
    section = mapping(raw, 'instruments', where, set(KNOWN_ARMS))
    bands = {arm: DEFAULT_BANDS_RGB[arm] for arm in arms}
    if psm1_band_rgb is not None:
        bands[PSM] = _rgb(psm1_band_rgb, 'instrument.band_rgb', where)
    for arm, entry in section.items():
        if arm not in arms:
            raise ScenarioError(f'{where}: instruments.{arm}: {arm} is not in arms '
                                f'({", ".join(arms)})')
        values = mapping(entry, f'instruments.{arm}', where, INSTRUMENT_KEYS)
        if 'band_rgb' not in values:
            continue
        if arm == PSM and psm1_band_rgb is not None:
            raise ScenarioError(f'{where}: instruments.{PSM}.band_rgb and instrument.band_rgb '
                                'both set (give one)')
        bands[arm] = _rgb(values['band_rgb'], f'instruments.{arm}.band_rgb', where)
    present = [arm for arm in arms if arm != PSM]
    for arm in present:
        if bands[arm] == bands[PSM]:
            raise ScenarioError(f'{where}: instruments.{arm}.band_rgb {list(bands[arm])} is '
                                f"{PSM}'s band colour: the instruments are told apart by it")
    return bands


def _rgb(value: Any, key: str, where: str) -> tuple[float, float, float]:
    r, g, b = vector(value, key, where, 3, 0.0, 1.0)
    return (r, g, b)
