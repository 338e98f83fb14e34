"""
sim_node's topics of the PSMs beyond PSM1 (PSM2): joint states and the band's visibility mask.

For every further arm of the scenario, with the frame's stamp like PSM1's: ``/<arm>/
measured_js`` (yaw ... wrist_yaw), ``/<arm>/jaw/measured_js`` (jaw), and with the mask on,
``/<arm>/truth/marker_mask`` (raw mono8; PNG on ``.../compressed`` when the camera is
compressed), QoS as PSM1's. A one-arm scenario creates none of them.
"""
from __future__ import annotations

from typing import Any, Callable

from builtin_interfaces.msg import Time
from common_pkg.contract import (COMPRESSED_SUFFIX, jaw_measured_js_topic, measured_js_topic,
                                 truth_marker_mask_topic)
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import QoSProfile
from sensor_msgs.msg import CompressedImage, Image, JointState
from sim_pkg.mask_transport import mask_message
from sim_pkg.simulator import SimFrame

# joint_state(stamp, frame, prefix, dVRK names): sim_node's JointState builder
JointStateBuilder = Callable[[Time, SimFrame, str, list[str]], JointState]


class ArmPublishers:
    """The joint-state and mask publishers of one further arm."""

    def __init__(self, node: Node, arm: str, qos: QoSProfile, mask: bool, png: bool) -> None:
        """Create the publishers (the mask's only when the mask is on)."""
        self.arm = arm
        self.prefix = f'{arm}_'
        self.joints = node.create_publisher(JointState, measured_js_topic(arm), qos)
        self.jaw = node.create_publisher(JointState, jaw_measured_js_topic(arm), qos)
        topic = truth_marker_mask_topic(arm)
        self.mask: Publisher | None = None
        if mask:
            self.mask = (node.create_publisher(CompressedImage, topic + COMPRESSED_SUFFIX, qos)
                         if png else node.create_publisher(Image, topic, qos))


class OtherArmTopics:
    """Publish the further arms' topics of each frame (none for a one-arm scenario)."""

    def __init__(self, node: Node, arms: tuple[str, ...], reference_arm: str, qos: QoSProfile,
                 mask: bool, png: bool) -> None:
        """Create the publishers of every arm of ``arms`` but the reference arm (PSM1)."""
        self.arms = [ArmPublishers(node, arm, qos, mask, png) for arm in arms
                     if arm != reference_arm]
        self._png = png

    def publish_joints(self, stamp: Time, frame: SimFrame, joint_state: JointStateBuilder,
                       names: list[str]) -> None:
        """Publish every further arm's joint states of a frame with its stamp."""
        for arm in self.arms:
            arm.joints.publish(joint_state(stamp, frame, arm.prefix, names))
            arm.jaw.publish(joint_state(stamp, frame, arm.prefix, ['jaw']))

    def publish_masks(self, frame: SimFrame, header: Any) -> None:
        """Publish every further arm's mask with the image's stamp and frame."""
        for arm in self.arms:
            mask = frame.arm_marker_masks.get(arm.arm)
            if arm.mask is not None and mask is not None:
                arm.mask.publish(mask_message(mask, header, self._png))

    def reliable(self) -> list[Publisher]:
        """Return the reliable publishers (all of them), for the start and end waits."""
        out = []
        for arm in self.arms:
            out += [arm.joints, arm.jaw] + ([arm.mask] if arm.mask is not None else [])
        return out

    def streams(self) -> list[Publisher]:
        """Return the joint-state publishers (a consumer and the recorder read them)."""
        return [arm.joints for arm in self.arms]
