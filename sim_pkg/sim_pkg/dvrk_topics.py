"""
The dVRK's own Cartesian and command topics of a simulated frame (messages only, no node).

A real dVRK PSM publishes ``/PSM1/measured_cp`` (PoseStamped: the tool tip in the arm's base
frame; with no base frame configured, the remote-centre frame of its kinematic chain, here the
site ``PSM1_rcm``) and ``/PSM1/setpoint_js`` (JointState: the commanded joints). `sim_node`
publishes them behind its ``publish_dvrk_topics`` parameter; tests build recordings with the
dVRK's topic set from the same functions.
"""
from __future__ import annotations

from builtin_interfaces.msg import Time
from common_pkg.contract import RCM_SITE, TOOL_TIP_SITE
from geometry_msgs.msg import PoseStamped
import mujoco
import numpy as np
from numpy.typing import NDArray
from sensor_msgs.msg import JointState
from sim_pkg import dh
from sim_pkg.simulator import PSM_PREFIX, SimFrame, Simulator

PSM_DVRK_NAMES = [j.name for j in dh.PSM_JOINTS]


def tool_tip_in_rcm(sim: Simulator) -> NDArray[np.float64]:
    """Return the tool tip's 4x4 pose in ``PSM1_rcm`` at the simulator's current state."""
    return np.linalg.inv(sim.site_pose(RCM_SITE)) @ sim.site_pose(TOOL_TIP_SITE)


def measured_cp(sim: Simulator, stamp: Time) -> PoseStamped:
    """Return the dVRK's measured_cp of the current state (frame_id ``PSM1_rcm``)."""
    t = tool_tip_in_rcm(sim)
    quat_wxyz = np.zeros(4)
    mujoco.mju_mat2Quat(quat_wxyz, np.ascontiguousarray(t[:3, :3]).reshape(-1))
    msg = PoseStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = RCM_SITE
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in t[:3, 3])
    o = msg.pose.orientation
    o.w, o.x, o.y, o.z = (float(v) for v in quat_wxyz)
    return msg


def setpoint_js(frame: SimFrame, stamp: Time) -> JointState:
    """Return the dVRK's setpoint_js of a frame: the commanded PSM joints, dVRK names."""
    msg = JointState()
    msg.header.stamp = stamp
    msg.name = list(PSM_DVRK_NAMES)
    msg.position = [float(frame.joint_commands[PSM_PREFIX + n]) for n in PSM_DVRK_NAMES]
    return msg
