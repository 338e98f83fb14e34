"""
The per-frame visibility truth of the band: a mono8 mask from two segmentation renders.

No ROS here. 255 where the band is seen, 128 where it is behind something opaque (a scene
object, the jaws, the tissue), 0 elsewhere. The first render draws what the camera image
draws except translucent objects (smoke, alpha < 0.5), and its band pixels are the visible
ones; the second draws the band's geom group alone, which gives its whole footprint; the
footprint minus the visible pixels is the hidden part. Fog does not hide the band here.
"""
from __future__ import annotations

from typing import Mapping, Sequence

import cv2
import mujoco
import numpy as np
from numpy.typing import NDArray
from sim_pkg.scene_conditions import SHOWN_GROUP
from sim_pkg.scene_generator import BAND_GROUP, HIDDEN_GROUP

VISIBLE = 255
HIDDEN = 128
ABSENT = 0


def _option(groups: tuple[int, ...]) -> mujoco.MjvOption:
    option = mujoco.MjvOption()
    option.geomgroup[:] = 0
    for g in groups:
        option.geomgroup[g] = 1
    # only geoms: no sites, joints or lights drawn into the segmentation
    option.sitegroup[:] = 0
    return option


def mask_from_segmentation(all_seg: NDArray[np.int32], band_seg: NDArray[np.int32],
                           band_geom: int) -> NDArray[np.uint8]:
    """Return the mask of two segmentation images (H x W x 2: object id, object type)."""
    geom = int(mujoco.mjtObj.mjOBJ_GEOM)
    visible = (all_seg[..., 0] == band_geom) & (all_seg[..., 1] == geom)
    footprint = (band_seg[..., 0] == band_geom) & (band_seg[..., 1] == geom)
    return mask_from_pixels(visible, footprint)


def mask_from_pixels(visible: NDArray[np.bool_], footprint: NDArray[np.bool_]
                     ) -> NDArray[np.uint8]:
    """Return the mask of the band's visible pixels and its whole footprint."""
    mask = np.zeros(visible.shape, dtype=np.uint8)
    mask[footprint] = HIDDEN
    mask[visible] = VISIBLE
    return mask


def id_colour(scene: mujoco.MjvScene, geom_id: int) -> tuple[int, int, int] | None:
    """Return the RGB that MuJoCo's id-colour render gives a model geom (None: not drawn)."""
    geom = int(mujoco.mjtObj.mjOBJ_GEOM)
    for g in scene.geoms[:scene.ngeom]:
        if g.objtype == geom and g.objid == geom_id and g.segid >= 0:
            code = g.segid + 1  # 0 is the background
            return code & 0xFF, (code >> 8) & 0xFF, (code >> 16) & 0xFF
    return None


class MarkerMaskRenderer:
    """Segmentation renders of the band with and without what stands in front of it."""

    def __init__(self, renderer: mujoco.Renderer, camera_id: int, band_geom: int,
                 model: mujoco.MjModel | None = None, fovy_deg: float | None = None,
                 source_map: NDArray[np.float64] | None = None,
                 arms: Mapping[str, tuple[int, Sequence[int]]] | None = None) -> None:
        """
        Use an existing renderer; segmentation is switched on only while the mask renders.

        :param arms: for several instruments (`render_arms`), each arm's band geom and the
            geoms of its footprint (band and shaft); model names the model they are on.

        :param fovy_deg: the camera's field of view for these renders (the wider one of a
            render with a distortion margin; model then names the model to set it on).
        :param source_map: H x W x 2, for every published pixel where it is in the render
            (the lens distortion's map): the mask is resampled through it, nearest neighbour,
            so that it describes the published image pixel for pixel.
        """
        self._renderer = renderer
        self._camera_id = camera_id
        self.band_geom = band_geom
        self._model = model
        self._fovy_deg = fovy_deg
        self._maps = None if source_map is None else (
            source_map[..., 0].astype(np.float32), source_map[..., 1].astype(np.float32))
        self._buffer = np.empty((renderer.height, renderer.width, 3), dtype=np.uint8)
        self._all = _option((SHOWN_GROUP, BAND_GROUP))
        self._band = _option((BAND_GROUP,))
        self._arms = dict(arms or {})

    def _update(self, data: mujoco.MjData, option: mujoco.MjvOption) -> None:
        if self._fovy_deg is None or self._model is None:
            self._renderer.update_scene(data, camera=self._camera_id, scene_option=option)
            return
        m = self._model
        fovy_deg = float(m.cam_fovy[self._camera_id])
        m.cam_fovy[self._camera_id] = self._fovy_deg
        try:
            self._renderer.update_scene(data, camera=self._camera_id, scene_option=option)
        finally:
            m.cam_fovy[self._camera_id] = fovy_deg

    def _band_pixels(self, data: mujoco.MjData, option: mujoco.MjvOption
                     ) -> NDArray[np.bool_]:
        """Return where the band is in an id-colour render with the given geom groups."""
        return self._bands_pixels(data, option, (self.band_geom,))[0]

    def _bands_pixels(self, data: mujoco.MjData, option: mujoco.MjvOption,
                      band_geoms: Sequence[int]) -> list[NDArray[np.bool_]]:
        """Return where each band is in one id-colour render with the given geom groups."""
        r = self._renderer
        self._update(data, option)
        colours = [id_colour(r.scene, geom) for geom in band_geoms]
        flags = r.scene.flags
        saved = flags.copy()
        # the id colours read as an rgb8 image: the renderer's own int32 segmentation output
        # adds a per-pixel lookup in Python for the one id needed here; no shadows,
        # reflections, skybox or fog, which an id render does not show
        flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = 1
        flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = 1
        for off in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION,
                    mujoco.mjtRndFlag.mjRND_SKYBOX, mujoco.mjtRndFlag.mjRND_FOG):
            flags[off] = 0
        try:
            rgb = r.render(out=self._buffer)
        finally:
            np.copyto(flags, saved)
        out = []
        for colour in colours:
            if colour is None:
                out.append(np.zeros(rgb.shape[:2], dtype=bool))
            elif r.scene.ngeom < 255:
                # every id fits the red byte (green and blue are 0 for all): one compare, 4x
                # faster
                out.append(rgb[..., 0] == colour[0])
            else:
                out.append((rgb[..., 0] == colour[0]) & (rgb[..., 1] == colour[1])
                           & (rgb[..., 2] == colour[2]))
        return out

    def render(self, data: mujoco.MjData) -> NDArray[np.uint8]:
        """Return the mask (H x W, uint8, top row first) of the current state."""
        visible = self._band_pixels(data, self._all)
        footprint = self._band_pixels(data, self._band)
        return self._published(mask_from_pixels(visible, footprint))

    def _published(self, mask: NDArray[np.uint8]) -> NDArray[np.uint8]:
        """Return a mask of the render resampled to the published image (the lens's map)."""
        if self._maps is not None:
            mask = cv2.remap(mask, self._maps[0], self._maps[1], cv2.INTER_NEAREST,
                             borderMode=cv2.BORDER_CONSTANT, borderValue=ABSENT)
        return mask

    def render_arms(self, data: mujoco.MjData) -> dict[str, NDArray[np.uint8]]:
        """
        Return every arm's mask of the current state, by arm name.

        One render of every opaque geom gives each band's visible pixels (another arm in
        front of a band hides it: 128); each band's footprint comes from a render of the
        footprint group with the other arms' band and shaft moved out of it for that render,
        so that another arm never shrinks a band's footprint.
        """
        arms = list(self._arms.items())
        visible = self._bands_pixels(data, self._all, [band for _, (band, _) in arms])
        groups = self._model.geom_group
        masks = {}
        for i, (arm, (band, _)) in enumerate(arms):
            others = [g for other, (_, geoms) in arms if other != arm for g in geoms]
            saved = groups[others].copy()
            groups[others] = HIDDEN_GROUP
            try:
                footprint = self._bands_pixels(data, self._band, (band,))[0]
            finally:
                groups[others] = saved
            masks[arm] = self._published(mask_from_pixels(visible[i], footprint))
        return masks
