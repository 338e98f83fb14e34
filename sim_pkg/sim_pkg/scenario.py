"""
Scenarios: YAML files describing camera, ECM pose, lighting, band colour, trajectory, duration.

Loading is strict: an unknown key, a wrong type or an out-of-range value raises ScenarioError
naming the key and the file. Missing keys take the defaults below (the built-in files spell
every key out).
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from common_pkg.contract import DEFAULT_BAND_RGB, DEFAULT_SCENARIO, PSM
from common_pkg.errors import YamlInputError
from common_pkg.yaml_io import load_yaml
from sim_pkg import dh
from sim_pkg.arms_config import DEFAULT_ARMS, DEFAULT_BANDS_RGB, parse_arms, parse_instruments
from sim_pkg.bimanual import all_preset_params, BIMANUAL_ARMS, is_bimanual
from sim_pkg.camera_effects import CameraEffects
from sim_pkg.errors import ScenarioError, TrajectoryError
from sim_pkg.model_files import scenario_path
from sim_pkg.scene_config import (EcmMotion, LightSpec, mapping, MaterialsConfig, parse_ecm_motion,
                                  parse_light, parse_materials, parse_scene, SceneConfig)
from sim_pkg.scene_generator import SCENE_OBJECT_SLOTS
from sim_pkg.stereo import parse_stereo, StereoConfig
from sim_pkg.trajectories import params_from_dict, SutureParams

MAX_IMAGE_SIDE_PX = 4096
MAX_RATE_HZ = 1000.0


@dataclass(frozen=True)
class CameraConfig:
    """The ECM camera: image size, vertical field of view, frame rate, image formation."""

    width: int = 640
    height: int = 480
    fovy_deg: float = 60.0
    rate_hz: float = 30.0
    effects: CameraEffects = field(default_factory=CameraEffects)
    # camera.stereo: two rectified eyes instead of the mono camera (None: mono)
    stereo: StereoConfig | None = None


@dataclass(frozen=True)
class EcmConfig:
    """The fixed ECM joint values (dVRK names; rad, insertion in m)."""

    yaw: float = 0.0
    pitch: float = 0.0
    insertion: float = 0.05
    roll: float = 0.0
    motion: EcmMotion = field(default_factory=EcmMotion)

    def as_dict(self) -> dict[str, float]:
        """Return the joint values by dVRK name."""
        return {'yaw': self.yaw, 'pitch': self.pitch, 'insertion': self.insertion,
                'roll': self.roll}


@dataclass(frozen=True)
class LightingConfig:
    """Light intensities (0..1, grey) and whether the overhead light casts shadows."""

    headlight_ambient: float = 0.25
    headlight_diffuse: float = 0.25
    overhead_diffuse: float = 0.45
    scope_light_diffuse: float = 0.55
    # off by default: shadows are about 4/5 of the render time on software GL
    shadows: bool = False
    # the endoscope's light (at the camera, along its axis), the overhead light and the side
    # light (off unless enabled): colour, intensity, position, falloff, shadows
    scope_light: LightSpec = field(default_factory=LightSpec)
    overhead_light: LightSpec = field(default_factory=LightSpec)
    side_light: LightSpec = field(default_factory=LightSpec)


@dataclass(frozen=True)
class TrajectoryConfig:
    """A trajectory preset and its typed parameters."""

    preset: str = 'suture'
    params: Any = field(default_factory=SutureParams)


@dataclass(frozen=True)
class Scenario:
    """A complete, validated scenario."""

    name: str = 'default'
    description: str = ''
    duration_s: float = 20.0
    seed: int = 0
    camera: CameraConfig = field(default_factory=CameraConfig)
    ecm: EcmConfig = field(default_factory=EcmConfig)
    lighting: LightingConfig = field(default_factory=LightingConfig)
    band_rgb: tuple[float, float, float] = DEFAULT_BAND_RGB
    # the PSMs in the scene (`arms`; PSM1 always) and the band colour of each one but PSM1
    # (`instruments`; PSM1's is band_rgb)
    arms: tuple[str, ...] = DEFAULT_ARMS
    instrument_bands: tuple[tuple[str, tuple[float, float, float]], ...] = ()
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)
    materials: MaterialsConfig = field(default_factory=MaterialsConfig)
    scene: SceneConfig = field(default_factory=SceneConfig)
    source: str = '<defaults>'

    def band_rgb_of(self, arm: str) -> tuple[float, float, float]:
        """Return an arm's band colour (PSM1: band_rgb; another: its instrument's)."""
        if arm == PSM:
            return self.band_rgb
        return dict(self.instrument_bands).get(arm, DEFAULT_BANDS_RGB[arm])

    def with_overrides(self, **changes: Any) -> 'Scenario':
        """Return a copy with top-level fields replaced (camera etc. as whole dataclasses)."""
        return replace(self, **changes)


def _type_name(value: Any) -> str:
    return type(value).__name__


def _number(value: Any, key: str, where: str, lo: float | None = None,
            hi: float | None = None, lo_open: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScenarioError(f'{where}: {key} must be a number, got {_type_name(value)} '
                            f'({value!r})')
    v = float(value)
    if v != v or v in (float('inf'), float('-inf')):
        raise ScenarioError(f'{where}: {key} must be finite, got {value!r}')
    if lo is not None and (v <= lo if lo_open else v < lo) or hi is not None and v > hi:
        low = f'({lo}' if lo_open else f'[{lo}'
        raise ScenarioError(f'{where}: {key} = {value!r} is out of range {low}, {hi}]')
    return v


def _integer(value: Any, key: str, where: str, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ScenarioError(f'{where}: {key} must be an integer, got {_type_name(value)} '
                            f'({value!r})')
    if not lo <= value <= hi:
        raise ScenarioError(f'{where}: {key} = {value!r} is out of range [{lo}, {hi}]')
    return value


CAMERA_GEOMETRY_KEYS = {'width', 'height', 'fovy_deg', 'rate_hz'}
CAMERA_EFFECT_KEYS = {'exposure_time_s', 'exposure', 'gain', 'full_well_e', 'read_noise_e',
                      'gamma', 'white_balance', 'vignetting', 'distortion', 'defocus_radius_px',
                      'jpeg_quality', 'drop_probability'}


def _numbers(value: Any, n: int, key: str, where: str, lo: float,
             hi: float) -> tuple[float, ...]:
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise ScenarioError(f'{where}: {key} must be a list of {n} numbers in [{lo}, {hi}], '
                            f'got {value!r}')
    return tuple(_number(v, key, where, lo, hi) for v in value)


def _camera_effects(d: dict[str, Any], rate_hz: float, where: str) -> CameraEffects:
    base = CameraEffects()
    exposure_time_s = _number(d.get('exposure_time_s', base.exposure_time_s),
                              'camera.exposure_time_s', where, 0.0, 1.0 / rate_hz)
    full_well_e = _number(d.get('full_well_e', base.full_well_e), 'camera.full_well_e', where,
                          0.0, 1e7)
    read_noise_e = _number(d.get('read_noise_e', base.read_noise_e), 'camera.read_noise_e',
                           where, 0.0, 1e5)
    if read_noise_e > 0.0 and full_well_e == 0.0:
        raise ScenarioError(f'{where}: camera.read_noise_e needs camera.full_well_e > 0 '
                            f'(electrons per full scale)')
    if 0.0 < full_well_e < 1.0:
        raise ScenarioError(f'{where}: camera.full_well_e = {full_well_e!r} must be 0 (no '
                            f'noise) or at least 1 electron')
    gamma_raw = d.get('gamma', 'srgb')
    gamma = (None if gamma_raw == 'srgb'
             else _number(gamma_raw, 'camera.gamma (or srgb)', where, 1.0, 4.0))
    jpeg_quality = _integer(d.get('jpeg_quality', base.jpeg_quality), 'camera.jpeg_quality',
                            where, 0, 100)
    return CameraEffects(
        exposure_time_s=exposure_time_s,
        exposure=_number(d.get('exposure', base.exposure), 'camera.exposure', where, 0.0,
                         100.0),
        gain=_number(d.get('gain', base.gain), 'camera.gain', where, 0.0, 100.0),
        full_well_e=full_well_e,
        read_noise_e=read_noise_e,
        gamma=gamma,
        white_balance=_numbers(d.get('white_balance', list(base.white_balance)), 3,
                               'camera.white_balance', where, 0.0, 10.0),
        vignetting=_number(d.get('vignetting', base.vignetting), 'camera.vignetting', where,
                           0.0, 1.0),
        distortion=_numbers(d.get('distortion', list(base.distortion)), 5, 'camera.distortion',
                            where, -10.0, 10.0),
        defocus_radius_px=_number(d.get('defocus_radius_px', base.defocus_radius_px),
                                  'camera.defocus_radius_px', where, 0.0, 50.0),
        jpeg_quality=jpeg_quality,
        drop_probability=_number(d.get('drop_probability', base.drop_probability),
                                 'camera.drop_probability', where, 0.0, 1.0),
    )


def _camera(raw: Any, where: str) -> CameraConfig:
    d = mapping(raw, 'camera', where, CAMERA_GEOMETRY_KEYS | CAMERA_EFFECT_KEYS | {'stereo'})
    base = CameraConfig()
    rate_hz = _number(d.get('rate_hz', base.rate_hz), 'camera.rate_hz', where, 0.0,
                      MAX_RATE_HZ, lo_open=True)
    return CameraConfig(
        width=_integer(d.get('width', base.width), 'camera.width', where, 1, MAX_IMAGE_SIDE_PX),
        height=_integer(d.get('height', base.height), 'camera.height', where, 1,
                        MAX_IMAGE_SIDE_PX),
        fovy_deg=_number(d.get('fovy_deg', base.fovy_deg), 'camera.fovy_deg', where, 1.0,
                         170.0),
        rate_hz=rate_hz,
        effects=_camera_effects(d, rate_hz, where),
        # the key's presence turns stereo on (an empty mapping: the default baseline)
        stereo=parse_stereo(d['stereo'], where) if 'stereo' in d else None,
    )


def _ecm(raw: Any, where: str) -> EcmConfig:
    d = mapping(raw, 'ecm', where, {'joint_positions', 'motion'})
    j = mapping(d.get('joint_positions'), 'ecm.joint_positions', where,
                {'yaw', 'pitch', 'insertion', 'roll'})
    base = EcmConfig().as_dict()
    values = {}
    for joint in dh.ECM_JOINTS:
        values[joint.name] = _number(j.get(joint.name, base[joint.name]),
                                     f'ecm.joint_positions.{joint.name}', where,
                                     joint.q_min, joint.q_max)
    motion = parse_ecm_motion(d.get('motion'), where)
    for joint, amplitude in zip(dh.ECM_JOINTS, motion.amplitude):
        q0 = values[joint.name]
        # q0 + A (sin - sin p) spans at most 2 |A| on either side; checked on that bound
        if q0 - 2.0 * abs(amplitude) < joint.q_min or q0 + 2.0 * abs(amplitude) > joint.q_max:
            raise ScenarioError(f'{where}: ecm.motion.amplitude.{joint.name} = {amplitude!r} '
                                f'takes the joint from {q0!r} beyond its range '
                                f'[{joint.q_min}, {joint.q_max}] (bound: q0 +- 2 |A|)')
    return EcmConfig(**values, motion=motion)


def _lighting(raw: Any, where: str) -> LightingConfig:
    names = ('headlight_ambient', 'headlight_diffuse', 'overhead_diffuse', 'scope_light_diffuse')
    lights = ('scope_light', 'overhead_light', 'side_light')
    d = mapping(raw, 'lighting', where, set(names) | {'shadows'} | set(lights))
    base = LightingConfig()
    values: dict[str, Any] = {n: _number(d.get(n, getattr(base, n)), f'lighting.{n}', where,
                                         0.0, 1.0) for n in names}
    shadows = d.get('shadows', base.shadows)
    if not isinstance(shadows, bool):
        raise ScenarioError(f'{where}: lighting.shadows must be true or false, got '
                            f'{shadows!r}')
    values['shadows'] = shadows
    for light in lights:
        # the scope light sits at the lens: colour, intensity and falloff, not its place
        values[light] = parse_light(d.get(light), f'lighting.{light}', where,
                                    movable=light != 'scope_light')
    if values['scope_light'].enabled is not None or values['overhead_light'].enabled is not None:
        raise ScenarioError(f'{where}: lighting.*.enabled is for the side_light only (dim the '
                            'others with intensity 0)')
    return LightingConfig(**values)


def parse_band_rgb(value: Any, key: str, where: str) -> tuple[float, float, float]:
    """Return a validated RGB triple in [0, 1]."""
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        raise ScenarioError(f'{where}: {key} must be a list of 3 numbers in [0, 1], got '
                            f'{value!r}')
    r, g, b = (_number(v, key, where, 0.0, 1.0) for v in value)
    return (r, g, b)


def _trajectory(raw: Any, where: str) -> TrajectoryConfig:
    d = mapping(raw, 'trajectory', where, {'preset', 'params'})
    preset = d.get('preset', 'suture')
    presets = all_preset_params()
    if not isinstance(preset, str) or preset not in presets:
        raise ScenarioError(f'{where}: trajectory.preset must be one of '
                            f'{", ".join(presets)}, got {preset!r}')
    params_raw = d.get('params') or {}
    if not isinstance(params_raw, dict):
        raise ScenarioError(f'{where}: trajectory.params must be a mapping')
    try:
        params = params_from_dict(preset, params_raw, where=f'{where}: ', presets=presets)
    except TrajectoryError as exc:
        raise ScenarioError(str(exc)) from exc
    return TrajectoryConfig(preset, params)


TOP_KEYS = {'name', 'description', 'duration_s', 'seed', 'camera', 'ecm', 'lighting',
            'instrument', 'trajectory', 'materials', 'scene', 'arms', 'instruments'}


def _check_arms_and_preset(arms: tuple[str, ...], preset: str, where: str) -> None:
    """Refuse a two-arm preset without both arms, or a second arm with a one-arm preset."""
    if is_bimanual(preset) and arms != BIMANUAL_ARMS:
        raise ScenarioError(f'{where}: trajectory.preset {preset} commands '
                            f'{", ".join(BIMANUAL_ARMS)}: arms must be '
                            f'[{", ".join(BIMANUAL_ARMS)}], got [{", ".join(arms)}]')
    if not is_bimanual(preset) and arms != DEFAULT_ARMS:
        raise ScenarioError(f'{where}: arms [{", ".join(arms)}] need a two-arm '
                            f'trajectory.preset (bimanual_suture); {preset} commands '
                            f'{DEFAULT_ARMS[0]} only')


def scenario_from_dict(raw: Any, where: str = '<dict>') -> Scenario:
    """Return a validated Scenario from parsed YAML; where names the source in errors."""
    d = mapping(raw, '', where, TOP_KEYS)
    name = d.get('name', Path(where).stem)
    if not isinstance(name, str) or not name:
        raise ScenarioError(f'{where}: name must be a non-empty string, got {name!r}')
    description = d.get('description', '')
    if not isinstance(description, str):
        raise ScenarioError(f'{where}: description must be a string')
    instrument = mapping(d.get('instrument'), 'instrument', where, {'band_rgb'})
    band_rgb = parse_band_rgb(instrument.get('band_rgb', list(DEFAULT_BAND_RGB)),
                              'instrument.band_rgb', where)
    arms = parse_arms(d.get('arms'), where)
    bands = parse_instruments(d.get('instruments'), arms,
                              band_rgb if 'band_rgb' in instrument else None, where)
    trajectory = _trajectory(d.get('trajectory'), where)
    _check_arms_and_preset(arms, trajectory.preset, where)
    return Scenario(
        name=name,
        description=description,
        duration_s=_number(d.get('duration_s', 20.0), 'duration_s', where, 0.0, 86400.0,
                           lo_open=True),
        seed=_integer(d.get('seed', 0), 'seed', where, 0, 2 ** 32 - 1),
        camera=_camera(d.get('camera'), where),
        ecm=_ecm(d.get('ecm'), where),
        lighting=_lighting(d.get('lighting'), where),
        band_rgb=bands[PSM],
        arms=arms,
        instrument_bands=tuple((arm, bands[arm]) for arm in arms if arm != PSM),
        trajectory=trajectory,
        materials=parse_materials(d.get('materials'), where),
        scene=parse_scene(d.get('scene'), where, SCENE_OBJECT_SLOTS),
        source=where,
    )


def load_scenario(name_or_path: str = DEFAULT_SCENARIO) -> Scenario:
    """Load and validate a built-in scenario by name, or a scenario file by path."""
    path = scenario_path(name_or_path)
    try:
        raw = load_yaml(path)
    except YamlInputError as exc:
        # The message names the file already (nesting bounded, one line).
        raise ScenarioError(f'cannot read scenario: {exc}') from None
    return scenario_from_dict(raw, str(path))
