"""
Scenario keys of the scene's conditions: lights, materials, scene objects, fog, ECM motion.

Pure data and strict parsing (no MuJoCo here; `scene_conditions.py` applies them). Every key
is optional and off by default: a scenario without them renders exactly as before. Errors
name the key and the file (ScenarioError), as the rest of the scenario loader does.

Frames of positions:

- ``scene``: the nominal camera's optical frame (z forward, x right, y down, at the ECM's
  default joint values), fixed in the world: an object there stays put when the ECM moves.
- ``camera``: the current optical frame (moves with the ECM, as the endoscope's light does).
- ``marker``: the nominal optical frame's axes, origin at the band's centre (follows the
  instrument without turning with it; for occluders and shadow casters that stay on the band).
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Any

from sim_pkg.errors import ScenarioError

FRAMES = ('scene', 'camera', 'marker')
SHAPES = ('box', 'ellipsoid', 'capsule', 'cylinder', 'sphere')
# Size parameters per shape (MuJoCo's geom size: half-sizes; capsule and cylinder: radius,
# half-length along the local z axis).
SHAPE_SIZES = {'box': 3, 'ellipsoid': 3, 'capsule': 2, 'cylinder': 2, 'sphere': 1}
TEXTURES = ('none', 'checker', 'gradient', 'noise')
MAX_INTENSITY = 20.0
MAX_OBJECT_SIZE_M = 0.5
MAX_DISTANCE_M = 2.0
# An object this transparent or more does not hide the band in the visibility mask.
TRANSLUCENT_ALPHA = 0.5


@dataclass(frozen=True)
class ObjectKind:
    """The defaults of one kind of scene object."""

    shape: str
    size_m: tuple[float, ...]
    rgb: tuple[float, float, float]
    alpha: float = 1.0
    specular: float = 0.3
    shininess: float = 0.3


# Sizes and colours of what an endoscope sees: tissue flaps, gauze, a second instrument's
# shaft, a green suture thread, a clip and a patch in the band's colour, blood, smoke.
OBJECT_KINDS: dict[str, ObjectKind] = {
    'flap': ObjectKind('ellipsoid', (0.012, 0.008, 0.0015), (0.80, 0.45, 0.45), 1.0, 0.4, 0.4),
    'gauze': ObjectKind('box', (0.010, 0.008, 0.001), (0.93, 0.93, 0.90), 1.0, 0.05, 0.1),
    'rod': ObjectKind('capsule', (0.0026, 0.05), (0.62, 0.63, 0.65), 1.0, 0.8, 0.8),
    'thread': ObjectKind('capsule', (0.0003, 0.02), (0.0, 0.8, 0.1), 1.0, 0.2, 0.3),
    'clip': ObjectKind('box', (0.0015, 0.004, 0.0008), (0.0, 0.8, 0.1), 1.0, 0.6, 0.6),
    'patch': ObjectKind('ellipsoid', (0.006, 0.004, 0.0004), (0.0, 0.8, 0.1), 1.0, 0.2, 0.3),
    'blood': ObjectKind('ellipsoid', (0.015, 0.010, 0.0008), (0.42, 0.02, 0.03), 1.0, 0.9, 0.9),
    'smoke': ObjectKind('sphere', (0.02,), (0.85, 0.85, 0.85), 0.3, 0.0, 0.0),
}


# --- strict field readers -----------------------------------------------------------------

def _type_name(value: Any) -> str:
    return type(value).__name__


def number(value: Any, key: str, where: str, lo: float, hi: float) -> float:
    """Return a finite number in [lo, hi], else raise ScenarioError naming key and file."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScenarioError(f'{where}: {key} must be a number, got {_type_name(value)} '
                            f'({value!r})')
    v = float(value)
    if not math.isfinite(v):
        raise ScenarioError(f'{where}: {key} must be finite, got {value!r}')
    if not lo <= v <= hi:
        raise ScenarioError(f'{where}: {key} = {value!r} is out of range [{lo}, {hi}]')
    return v


def boolean(value: Any, key: str, where: str) -> bool:
    """Return a bool, else raise ScenarioError."""
    if not isinstance(value, bool):
        raise ScenarioError(f'{where}: {key} must be true or false, got {value!r}')
    return value


def vector(value: Any, key: str, where: str, n: int, lo: float,
           hi: float) -> tuple[float, ...]:
    """Return a list of n numbers in [lo, hi] as a tuple."""
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise ScenarioError(f'{where}: {key} must be a list of {n} numbers, got {value!r}')
    return tuple(number(v, key, where, lo, hi) for v in value)


def mapping(value: Any, key: str, where: str, allowed: set[str]) -> dict[str, Any]:
    """Return a mapping whose keys are all allowed (None: empty)."""
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise ScenarioError(f'{where}: {key} must be a mapping, got {_type_name(value)}')
    for k in value:
        if k not in allowed:
            raise ScenarioError(f'{where}: unknown key {key + "." if key else ""}{k} '
                                f'(allowed: {", ".join(sorted(allowed))})')
    return value


def choice(value: Any, key: str, where: str, allowed: tuple[str, ...]) -> str:
    """Return one of the allowed strings."""
    if not isinstance(value, str) or value not in allowed:
        raise ScenarioError(f'{where}: {key} must be one of {", ".join(allowed)}, got '
                            f'{value!r}')
    return value


def _rgb(value: Any, key: str, where: str) -> tuple[float, float, float]:
    r, g, b = vector(value, key, where, 3, 0.0, 1.0)
    return (r, g, b)


# --- lights -------------------------------------------------------------------------------

@dataclass(frozen=True)
class LightSpec:
    """Changes to one light; None keeps the model's value."""

    enabled: bool | None = None
    rgb: tuple[float, float, float] | None = None
    intensity: float | None = None  # diffuse = intensity * rgb; may exceed 1 (saturates)
    specular: float | None = None
    pos_m: tuple[float, float, float] | None = None
    aim_m: tuple[float, float, float] | None = None
    attenuation: tuple[float, float, float] | None = None  # 1 / (c + l d + q d^2), d in m
    cutoff_deg: float | None = None
    exponent: float | None = None
    castshadow: bool | None = None

    def is_default(self) -> bool:
        """Return True when the spec changes nothing."""
        return self == LightSpec()


LIGHT_KEYS = {'enabled', 'rgb', 'intensity', 'specular', 'pos_m', 'aim_m', 'attenuation',
              'cutoff_deg', 'exponent', 'castshadow'}


def parse_light(raw: Any, key: str, where: str, movable: bool = True) -> LightSpec:
    """Return the LightSpec of one ``lighting.<light>`` mapping."""
    allowed = LIGHT_KEYS if movable else LIGHT_KEYS - {'pos_m', 'aim_m'}
    d = mapping(raw, key, where, allowed)
    out: dict[str, Any] = {}
    if 'enabled' in d:
        out['enabled'] = boolean(d['enabled'], f'{key}.enabled', where)
    if 'castshadow' in d:
        out['castshadow'] = boolean(d['castshadow'], f'{key}.castshadow', where)
    if 'rgb' in d:
        out['rgb'] = _rgb(d['rgb'], f'{key}.rgb', where)
    for name, hi in (('intensity', MAX_INTENSITY), ('specular', MAX_INTENSITY),
                     ('cutoff_deg', 90.0), ('exponent', 128.0)):
        if name in d:
            out[name] = number(d[name], f'{key}.{name}', where, 0.0, hi)
    for name in ('pos_m', 'aim_m'):
        if name in d:
            out[name] = vector(d[name], f'{key}.{name}', where, 3, -MAX_DISTANCE_M,
                               MAX_DISTANCE_M)
    if 'pos_m' in out and 'aim_m' in out and out['pos_m'] == out['aim_m']:
        raise ScenarioError(f'{where}: {key}.aim_m must differ from {key}.pos_m')
    if 'attenuation' in d:
        att = vector(d['attenuation'], f'{key}.attenuation', where, 3, 0.0, 1e6)
        if att[0] <= 0.0 and att[1] <= 0.0 and att[2] <= 0.0:
            raise ScenarioError(f'{where}: {key}.attenuation needs a positive term')
        out['attenuation'] = att
    return LightSpec(**out)


# --- materials ----------------------------------------------------------------------------

@dataclass(frozen=True)
class MaterialSpec:
    """Changes to one surface's material; None keeps the model's value."""

    rgb: tuple[float, float, float] | None = None
    specular: float | None = None
    shininess: float | None = None
    reflectance: float | None = None
    texture: str = 'none'  # tissue only: none, checker, gradient, noise (seeded)
    texture_contrast: float = 0.3  # depth of the texture's modulation of the colour
    texture_scale_m: float = 0.01  # size of the texture's features (checker square, blob)


@dataclass(frozen=True)
class MaterialsConfig:
    """The materials section: the shaft, the jaws (and clevis, wrist), the tissue."""

    shaft: MaterialSpec = field(default_factory=MaterialSpec)
    jaws: MaterialSpec | None = None  # None: the jaws keep their plain colour
    tissue: MaterialSpec = field(default_factory=MaterialSpec)


def _material(raw: Any, key: str, where: str, texture: bool) -> MaterialSpec:
    allowed = {'rgb', 'specular', 'shininess', 'reflectance'}
    if texture:
        allowed |= {'texture', 'texture_contrast', 'texture_scale_m'}
    d = mapping(raw, key, where, allowed)
    out: dict[str, Any] = {}
    if 'rgb' in d:
        out['rgb'] = _rgb(d['rgb'], f'{key}.rgb', where)
    for name in ('specular', 'shininess', 'reflectance', 'texture_contrast'):
        if name in d:
            out[name] = number(d[name], f'{key}.{name}', where, 0.0, 1.0)
    if 'texture' in d:
        out['texture'] = choice(d['texture'], f'{key}.texture', where, TEXTURES)
    if 'texture_scale_m' in d:
        out['texture_scale_m'] = number(d['texture_scale_m'], f'{key}.texture_scale_m', where,
                                        0.001, 0.08)
    return MaterialSpec(**out)


def parse_materials(raw: Any, where: str) -> MaterialsConfig:
    """Return the materials section."""
    d = mapping(raw, 'materials', where, {'shaft', 'jaws', 'tissue'})
    return MaterialsConfig(
        shaft=_material(d.get('shaft'), 'materials.shaft', where, False),
        jaws=_material(d['jaws'], 'materials.jaws', where, False) if 'jaws' in d else None,
        tissue=_material(d.get('tissue'), 'materials.tissue', where, True),
    )


# --- scene objects and fog ----------------------------------------------------------------

@dataclass(frozen=True)
class Keyframe:
    """A scene object's position at a time (min-jerk blend between keyframes)."""

    t_s: float
    xyz_m: tuple[float, float, float]


@dataclass(frozen=True)
class SceneObject:
    """One occluder or distractor: shape, look, frame, path and when it is shown."""

    kind: str
    shape: str
    size_m: tuple[float, ...]
    rgb: tuple[float, float, float]
    alpha: float
    specular: float
    shininess: float
    frame: str
    euler_deg: tuple[float, float, float]
    path: tuple[Keyframe, ...]
    visible: tuple[tuple[float, float], ...]  # [on, off) intervals in s; empty: always
    loop_s: float  # 0: no repetition; else path and visibility repeat with this period

    @property
    def hides_band(self) -> bool:
        """Return True when the object is opaque enough to hide the band in the mask."""
        return self.alpha >= TRANSLUCENT_ALPHA


@dataclass(frozen=True)
class FogConfig:
    """MuJoCo's linear fog: none before start_m, full colour at end_m from the camera."""

    start_m: float
    end_m: float
    rgb: tuple[float, float, float]


@dataclass(frozen=True)
class SceneConfig:
    """The scene section: objects and fog."""

    objects: tuple[SceneObject, ...] = ()
    fog: FogConfig | None = None


OBJECT_KEYS = {'kind', 'shape', 'size_m', 'rgb', 'alpha', 'specular', 'shininess', 'frame',
               'euler_deg', 'xyz_m', 'path', 'visible', 'loop_s'}


def _path(d: dict[str, Any], key: str, where: str) -> tuple[Keyframe, ...]:
    if 'xyz_m' in d and 'path' in d:
        raise ScenarioError(f'{where}: {key} takes xyz_m (fixed) or path (moving), not both')
    if 'xyz_m' in d:
        xyz = vector(d['xyz_m'], f'{key}.xyz_m', where, 3, -MAX_DISTANCE_M, MAX_DISTANCE_M)
        return (Keyframe(0.0, (xyz[0], xyz[1], xyz[2])),)
    raw = d.get('path')
    if not isinstance(raw, list) or not raw:
        raise ScenarioError(f'{where}: {key} needs xyz_m or a non-empty path list of '
                            '{t_s, xyz_m}')
    keys: list[Keyframe] = []
    for i, item in enumerate(raw):
        k = mapping(item, f'{key}.path[{i}]', where, {'t_s', 'xyz_m'})
        if 't_s' not in k or 'xyz_m' not in k:
            raise ScenarioError(f'{where}: {key}.path[{i}] needs t_s and xyz_m')
        t = number(k['t_s'], f'{key}.path[{i}].t_s', where, 0.0, 86400.0)
        if keys and t <= keys[-1].t_s:
            raise ScenarioError(f'{where}: {key}.path times must increase ({t} after '
                                f'{keys[-1].t_s})')
        xyz = vector(k['xyz_m'], f'{key}.path[{i}].xyz_m', where, 3, -MAX_DISTANCE_M,
                     MAX_DISTANCE_M)
        keys.append(Keyframe(t, (xyz[0], xyz[1], xyz[2])))
    return tuple(keys)


def _visible(raw: Any, key: str, where: str) -> tuple[tuple[float, float], ...]:
    if raw is None:
        return ()
    if not isinstance(raw, list):
        raise ScenarioError(f'{where}: {key} must be a list of [on_s, off_s] intervals')
    out: list[tuple[float, float]] = []
    for i, item in enumerate(raw):
        on, off = vector(item, f'{key}[{i}]', where, 2, 0.0, 86400.0)
        if off <= on or (out and on < out[-1][1]):
            raise ScenarioError(f'{where}: {key}[{i}] = {item!r}: intervals must be '
                                'increasing and not overlap, off after on')
        out.append((on, off))
    return tuple(out)


def _object(raw: Any, i: int, where: str) -> SceneObject:
    key = f'scene.objects[{i}]'
    d = mapping(raw, key, where, OBJECT_KEYS)
    if 'kind' not in d:
        raise ScenarioError(f'{where}: {key}.kind is required (one of '
                            f'{", ".join(OBJECT_KINDS)})')
    kind = choice(d['kind'], f'{key}.kind', where, tuple(OBJECT_KINDS))
    base = OBJECT_KINDS[kind]
    shape = choice(d.get('shape', base.shape), f'{key}.shape', where, SHAPES)
    if 'size_m' in d:
        size = vector(d['size_m'], f'{key}.size_m', where, SHAPE_SIZES[shape], 1e-5,
                      MAX_OBJECT_SIZE_M)
    elif shape == base.shape:
        size = base.size_m
    else:
        raise ScenarioError(f'{where}: {key}.size_m is required when shape differs from the '
                            f"kind's ({base.shape})")
    euler = vector(d.get('euler_deg', [0.0, 0.0, 0.0]), f'{key}.euler_deg', where, 3, -360.0,
                   360.0)
    return SceneObject(
        kind=kind, shape=shape, size_m=size,
        rgb=_rgb(d['rgb'], f'{key}.rgb', where) if 'rgb' in d else base.rgb,
        alpha=number(d.get('alpha', base.alpha), f'{key}.alpha', where, 0.0, 1.0),
        specular=number(d.get('specular', base.specular), f'{key}.specular', where, 0.0, 1.0),
        shininess=number(d.get('shininess', base.shininess), f'{key}.shininess', where, 0.0,
                         1.0),
        frame=choice(d.get('frame', 'scene'), f'{key}.frame', where, FRAMES),
        euler_deg=(euler[0], euler[1], euler[2]),
        path=_path(d, key, where),
        visible=_visible(d.get('visible'), f'{key}.visible', where),
        loop_s=number(d.get('loop_s', 0.0), f'{key}.loop_s', where, 0.0, 86400.0),
    )


def parse_scene(raw: Any, where: str, max_per_shape: int) -> SceneConfig:
    """Return the scene section; at most max_per_shape objects of one shape (model slots)."""
    d = mapping(raw, 'scene', where, {'objects', 'fog'})
    objects_raw = d.get('objects') or []
    if not isinstance(objects_raw, list):
        raise ScenarioError(f'{where}: scene.objects must be a list')
    objects = tuple(_object(o, i, where) for i, o in enumerate(objects_raw))
    for shape in SHAPES:
        n = sum(o.shape == shape for o in objects)
        if n > max_per_shape:
            raise ScenarioError(f'{where}: scene.objects has {n} of shape {shape}; the model '
                                f'holds {max_per_shape} per shape')
    fog = None
    if d.get('fog') is not None:
        f = mapping(d['fog'], 'scene.fog', where, {'start_m', 'end_m', 'rgb'})
        start = number(f.get('start_m', 0.0), 'scene.fog.start_m', where, 0.0, MAX_DISTANCE_M)
        end = number(f.get('end_m', 0.5), 'scene.fog.end_m', where, 0.0, 100.0)
        if end <= start:
            raise ScenarioError(f'{where}: scene.fog.end_m must be > start_m')
        fog = FogConfig(start, end, _rgb(f.get('rgb', [0.8, 0.8, 0.8]), 'scene.fog.rgb',
                                         where))
    return SceneConfig(objects=objects, fog=fog)


# --- ECM motion ---------------------------------------------------------------------------

ECM_JOINT_KEYS = ('yaw', 'pitch', 'insertion', 'roll')


@dataclass(frozen=True)
class EcmMotion:
    """
    The ECM's motion about its joint_positions: one ramped sinusoid per joint.

    q_j(t) = q0_j + A_j (sin(phi_j(t) + p_j) - sin(p_j)), phi_j's rate rising from 0 to
    2 pi speed / period_j over ramp_s, so the ECM starts at rest on q0 (C2).
    """

    amplitude: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)  # rad, rad, m, rad
    period_s: tuple[float, float, float, float] = (8.0, 8.0, 8.0, 8.0)
    phase_deg: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    ramp_s: float = 1.0
    speed: float = 1.0

    @property
    def moving(self) -> bool:
        """Return True when any joint moves."""
        return any(a != 0.0 for a in self.amplitude)


def _per_joint(raw: Any, key: str, where: str, default: float, lo: float,
               hi: float) -> tuple[float, float, float, float]:
    d = mapping(raw, key, where, set(ECM_JOINT_KEYS))
    v = [number(d.get(j, default), f'{key}.{j}', where, lo, hi) for j in ECM_JOINT_KEYS]
    return (v[0], v[1], v[2], v[3])


def parse_ecm_motion(raw: Any, where: str) -> EcmMotion:
    """Return the ``ecm.motion`` mapping (joint limits are checked by the caller)."""
    d = mapping(raw, 'ecm.motion', where, {'amplitude', 'period_s', 'phase_deg', 'ramp_s',
                                           'speed'})
    period = _per_joint(d.get('period_s'), 'ecm.motion.period_s', where, 8.0, 0.1, 3600.0)
    return EcmMotion(
        amplitude=_per_joint(d.get('amplitude'), 'ecm.motion.amplitude', where, 0.0, -3.2,
                             3.2),
        period_s=period,
        phase_deg=_per_joint(d.get('phase_deg'), 'ecm.motion.phase_deg', where, 0.0, -360.0,
                             360.0),
        ramp_s=number(d.get('ramp_s', 1.0), 'ecm.motion.ramp_s', where, 0.0, 600.0),
        speed=number(d.get('speed', 1.0), 'ecm.motion.speed', where, 0.01, 100.0),
    )
