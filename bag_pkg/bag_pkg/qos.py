"""
QoS profiles as rosbag2 stores them: plain dicts in the metadata version 9 form.

A profile is a dict with the keys of rosbag2's ``Rosbag2QoS`` YAML encoding, in its order:
``history``, ``depth``, ``reliability``, ``durability``, ``deadline``, ``lifespan``,
``liveliness``, ``liveliness_lease_duration`` (times as ``{'sec', 'nsec'}``) and
``avoid_ros_namespace_conventions``; policies are the lower-case rmw names ('keep_last',
'reliable', 'best_effort', 'volatile', 'transient_local', 'automatic', 'unknown', ...).
The channel metadata ``offered_qos_profiles`` holds a list of them dumped as a YAML string;
metadata.yaml (version 9) holds the list itself.
"""
from typing import Any, Dict, List, Optional, Sequence

from bag_pkg.errors import BagWriteError
from common_pkg.errors import YamlInputError
from common_pkg.yaml_io import loads_yaml
import yaml

QosDict = Dict[str, Any]

# RMW_DURATION_INFINITE as rosbag2 writes it.
INFINITE_TIME: Dict[str, int] = {'sec': 9223372036, 'nsec': 854775807}
_INFINITE_NS = 9223372036854775807

HISTORY = ('system_default', 'keep_last', 'keep_all', 'unknown')
RELIABILITY = ('system_default', 'reliable', 'best_effort', 'unknown', 'best_available')
DURABILITY = ('system_default', 'transient_local', 'volatile', 'unknown', 'best_available')
LIVELINESS = ('system_default', 'automatic', 'manual_by_topic', 'unknown', 'best_available')
_KEYS = ('history', 'depth', 'reliability', 'durability', 'deadline', 'lifespan', 'liveliness',
         'liveliness_lease_duration', 'avoid_ros_namespace_conventions')


def time_dict(duration_ns: Optional[int]) -> Dict[str, int]:
    """Return a rosbag2 {'sec', 'nsec'} time; None, negative or huge durations are infinite."""
    if duration_ns is None or duration_ns < 0 or duration_ns >= _INFINITE_NS:
        return dict(INFINITE_TIME)
    sec, nsec = divmod(int(duration_ns), 1_000_000_000)
    if sec >= 0x7FFFFFFF:   # the pre-Galactic "infinite" values of the DDS vendors
        return dict(INFINITE_TIME)
    return {'sec': sec, 'nsec': nsec}


def qos_profile(reliability: str = 'reliable', durability: str = 'volatile',
                history: str = 'keep_last', depth: int = 10,
                deadline_ns: Optional[int] = None, lifespan_ns: Optional[int] = None,
                liveliness: str = 'automatic',
                liveliness_lease_duration_ns: Optional[int] = None,
                avoid_ros_namespace_conventions: bool = False) -> QosDict:
    """Return one QoS profile dict; durations of None mean infinite."""
    profile = {
        'history': history,
        'depth': int(depth),
        'reliability': reliability,
        'durability': durability,
        'deadline': time_dict(deadline_ns),
        'lifespan': time_dict(lifespan_ns),
        'liveliness': liveliness,
        'liveliness_lease_duration': time_dict(liveliness_lease_duration_ns),
        'avoid_ros_namespace_conventions': bool(avoid_ros_namespace_conventions),
    }
    validate_profile(profile)
    return profile


def validate_profile(profile: QosDict) -> None:
    """Check that a profile dict has every key with a known value, else BagWriteError."""
    if not isinstance(profile, dict):
        raise BagWriteError(f'a QoS profile must be a dict, got {type(profile).__name__}')
    missing = [key for key in _KEYS if key not in profile]
    if missing:
        raise BagWriteError(f'QoS profile misses {", ".join(missing)}')
    for key, allowed in (('history', HISTORY), ('reliability', RELIABILITY),
                         ('durability', DURABILITY), ('liveliness', LIVELINESS)):
        if profile[key] not in allowed:
            raise BagWriteError(
                f'QoS {key} {profile[key]!r} is not one of {", ".join(allowed)}')


def normalize_profiles(profiles: Optional[Sequence[QosDict]]) -> List[QosDict]:
    """Return the profiles as a list of dicts with keys in rosbag2 order, validated."""
    result = []
    for profile in profiles or ():
        validate_profile(profile)
        result.append({key: profile[key] for key in _KEYS})
    return result


def dump_profiles(profiles: Sequence[QosDict]) -> str:
    """Return the profiles as the YAML string rosbag2 puts into the channel metadata."""
    if not profiles:
        return ''
    return yaml.safe_dump(list(profiles), sort_keys=False, default_flow_style=False).rstrip('\n')


# The rmw enum values that Humble and Iron (metadata version 8 and older) store as integers.
_ENUMS = {
    'history': {0: 'system_default', 1: 'keep_last', 2: 'keep_all', 3: 'unknown'},
    'reliability': {0: 'system_default', 1: 'reliable', 2: 'best_effort', 3: 'unknown',
                    4: 'best_available'},
    'durability': {0: 'system_default', 1: 'transient_local', 2: 'volatile', 3: 'unknown',
                   4: 'best_available'},
    # 2 is the deprecated manual_by_node, which rmw treats as manual_by_topic.
    'liveliness': {0: 'system_default', 1: 'automatic', 2: 'manual_by_topic',
                   3: 'manual_by_topic', 4: 'unknown', 5: 'best_available'},
}
_DEFAULTS = {'history': 'keep_last', 'depth': 10, 'reliability': 'reliable',
             'durability': 'volatile', 'liveliness': 'automatic',
             'avoid_ros_namespace_conventions': False}


def _normalized(profile: QosDict) -> Optional[QosDict]:
    """Return a profile in the version 9 form (names, every key), or None if unusable."""
    out: QosDict = {}
    for key in _KEYS:
        value = profile.get(key, _DEFAULTS.get(key))
        if key in _ENUMS:
            if isinstance(value, int) and not isinstance(value, bool):
                value = _ENUMS[key].get(value, 'unknown')
            elif isinstance(value, str):
                value = value.lower()
            else:
                return None
        elif key in ('deadline', 'lifespan', 'liveliness_lease_duration'):
            if value is None:
                value = dict(INFINITE_TIME)
            elif not (isinstance(value, dict) and isinstance(value.get('sec'), int)
                      and isinstance(value.get('nsec'), int)):
                return None
            else:
                value = {'sec': value['sec'], 'nsec': value['nsec']}
        out[key] = value
    try:
        validate_profile(out)
    except BagWriteError:
        return None
    return out


def load_profiles(text: Any) -> List[QosDict]:
    """
    Parse offered_qos_profiles from a YAML string (channel metadata, v8) or a list (v9).

    Integer policies (Humble, Iron) become the names Jazzy writes, missing keys their rmw
    defaults; a profile that is neither is left out.
    """
    if not text:
        return []
    if isinstance(text, str):
        try:
            text = loads_yaml(text, 'offered_qos_profiles')
        except YamlInputError:
            return []
    if not isinstance(text, list):
        return []
    profiles = (_normalized(p) for p in text if isinstance(p, dict))
    return [p for p in profiles if p is not None]
