"""
The system contract's names: topics, frames, the default scenario and band colour.

Every package imports these instead of spelling them, so that a name changes in one place.
Pure data (no ROS import). Mono, one-instrument scenarios use exactly the names below; the
per-arm helpers give the same names for another arm (``PSM2``).

The contract, in short:

- The simulator publishes ``/clock``, the camera image (rgb8, sensor-data QoS) and its
  camera info with the same stamp, and the joint states of every arm (dVRK names, one message
  per camera frame with that frame's stamp).
- The kinematics node publishes the truth pose of the marker (the centre of the instrument's
  coloured band, x along the shaft toward the tip) and of the tool tip, in the camera's
  optical frame (REP 103: z forward, x right, y down), stamp = joint-state stamp.
- The tracker publishes its estimate of the marker pose in the same frame, stamp = image
  stamp, orientation the rotation about the optical axis by the in-image angle.
- Every node publishes ``/diagnostics``.
"""
from __future__ import annotations

CLOCK_TOPIC = '/clock'
DIAGNOSTICS_TOPIC = '/diagnostics'

PSM = 'PSM1'
ECM = 'ECM'
# The second instrument of bimanual scenarios; one-arm scenarios have PSM1 only.
PSM2 = 'PSM2'

CAMERA_NAMESPACE = '/ECM/camera'
IMAGE_TOPIC = f'{CAMERA_NAMESPACE}/image_raw'
CAMERA_INFO_TOPIC = f'{CAMERA_NAMESPACE}/camera_info'
COMPRESSED_SUFFIX = '/compressed'
# image_transport's compressed transport of the camera (sim_node/tracker_node image_transport)
IMAGE_COMPRESSED_TOPIC = f'{IMAGE_TOPIC}{COMPRESSED_SUFFIX}'

CAMERA_SITE = 'ECM_camera'
OPTICAL_FRAME = 'ECM_camera_optical'

# Stereo scenarios (``camera.stereo``): two parallel rectified cameras in the endoscope's tip,
# one stamp for both images of a pair. The left camera is the reference: the tracker and the
# truth report in its optical frame. The right camera's projection P has Tx = -fx * baseline
# (ROS's stereo convention). Mono scenarios use the ``/ECM/camera`` names above, unchanged.
STEREO_EYES = ('left', 'right')
# The dVRK Classic 12 mm endoscope's baseline (m), the default of ``camera.stereo.baseline_m``.
DEFAULT_STEREO_BASELINE_M = 0.0055


def stereo_namespace(eye: str) -> str:
    """Return a stereo eye's camera namespace (``/ECM/left``, ``/ECM/right``)."""
    return f'/{ECM}/{eye}'


def stereo_image_topic(eye: str) -> str:
    """Return a stereo eye's image topic (``/ECM/left/image_raw``)."""
    return f'{stereo_namespace(eye)}/image_raw'


def stereo_camera_info_topic(eye: str) -> str:
    """Return a stereo eye's camera info topic (``/ECM/left/camera_info``)."""
    return f'{stereo_namespace(eye)}/camera_info'


def stereo_camera_site(eye: str) -> str:
    """Return a stereo eye's MuJoCo camera name (``ECM_left``)."""
    return f'{ECM}_{eye}'


def stereo_optical_frame(eye: str) -> str:
    """Return a stereo eye's optical frame and model site (``ECM_left_optical``)."""
    return f'{ECM}_{eye}_optical'


LEFT_IMAGE_TOPIC = stereo_image_topic('left')
RIGHT_IMAGE_TOPIC = stereo_image_topic('right')
LEFT_CAMERA_INFO_TOPIC = stereo_camera_info_topic('left')
RIGHT_CAMERA_INFO_TOPIC = stereo_camera_info_topic('right')
LEFT_OPTICAL_FRAME = stereo_optical_frame('left')
RIGHT_OPTICAL_FRAME = stereo_optical_frame('right')

DEFAULT_SCENARIO = 'suture'
# The band colour of the default scenarios (linear RGB in [0, 1]): the one the tracker's
# shipped HSV range is tuned for.
DEFAULT_BAND_RGB = (0.0, 0.8, 0.1)
# The second instrument's default band colour: a blue that neither the tissue (red-pink) nor
# the first band (green) shares.
DEFAULT_BAND_RGB_PSM2 = (0.05, 0.25, 0.9)


def measured_js_topic(arm: str) -> str:
    """Return an arm's joint-state topic (``/PSM1/measured_js``, ``/ECM/measured_js``)."""
    return f'/{arm}/measured_js'


def jaw_measured_js_topic(arm: str) -> str:
    """Return a PSM's jaw joint-state topic (``/PSM1/jaw/measured_js``)."""
    return f'/{arm}/jaw/measured_js'


def truth_marker_pose_topic(arm: str) -> str:
    """Return the truth topic of an arm's marker (``/PSM1/truth/marker_pose``)."""
    return f'/{arm}/truth/marker_pose'


def truth_tool_tip_pose_topic(arm: str) -> str:
    """Return the truth topic of an arm's tool tip (``/PSM1/truth/tool_tip_pose``)."""
    return f'/{arm}/truth/tool_tip_pose'


def truth_marker_mask_topic(arm: str) -> str:
    """
    Return the visibility truth topic of an arm's band (``/PSM1/truth/marker_mask``).

    mono8, the camera image's stamp and size: 255 where the band is visible, 128 where
    something in front of it hides it, 0 elsewhere.
    """
    return f'/{arm}/truth/marker_mask'


def measured_cp_topic(arm: str) -> str:
    """
    Return an arm's Cartesian pose topic as the dVRK publishes it (``/PSM1/measured_cp``).

    geometry_msgs/PoseStamped: the tool tip in the arm's base frame (the PSM's remote-centre
    frame ``PSM1_rcm`` when no base frame is configured).
    """
    return f'/{arm}/measured_cp'


def setpoint_js_topic(arm: str) -> str:
    """Return an arm's commanded joint-state topic, the dVRK's (``/PSM1/setpoint_js``)."""
    return f'/{arm}/setpoint_js'


def tracker_pose_topic(arm: str) -> str:
    """Return the tracker's estimate topic of an arm (``/PSM1/tracker/marker_pose``)."""
    return f'/{arm}/tracker/marker_pose'


def tracker_pose_cov_topic(arm: str) -> str:
    """
    Return the tracker's filtered estimate topic (``/PSM1/tracker/marker_pose_cov``).

    geometry_msgs/PoseWithCovarianceStamped, same stamp and frame as the PoseStamped.
    """
    return f'/{arm}/tracker/marker_pose_cov'


def tracker_status_topic(arm: str) -> str:
    """
    Return the tracker's per-frame status topic (``/PSM1/tracker/status``).

    diagnostic_msgs/DiagnosticStatus: tracked, predicted or lost, with the confidence and the
    filtered image-plane state as key-values (the image stamp in ``stamp_ns``).
    """
    return f'/{arm}/tracker/status'


def tracker_overlay_topic(arm: str) -> str:
    """Return the tracker's overlay image topic (``/PSM1/tracker/overlay``)."""
    return f'/{arm}/tracker/overlay'


def site_name(arm: str, site: str) -> str:
    """Return the name of an arm's model site: ``PSM1_marker`` for arm PSM1, site marker."""
    return f'{arm}_{site}'


PSM_JS_TOPIC = measured_js_topic(PSM)
PSM_JAW_JS_TOPIC = jaw_measured_js_topic(PSM)
PSM_MEASURED_CP_TOPIC = measured_cp_topic(PSM)
PSM_SETPOINT_JS_TOPIC = setpoint_js_topic(PSM)
ECM_JS_TOPIC = measured_js_topic(ECM)
TRUTH_MARKER_POSE_TOPIC = truth_marker_pose_topic(PSM)
TRUTH_TOOL_TIP_POSE_TOPIC = truth_tool_tip_pose_topic(PSM)
TRUTH_MARKER_MASK_TOPIC = truth_marker_mask_topic(PSM)
# the mask as PNG (sim_node with image_transport compressed), image_transport's naming
TRUTH_MARKER_MASK_COMPRESSED_TOPIC = f'{TRUTH_MARKER_MASK_TOPIC}{COMPRESSED_SUFFIX}'
TRACKER_POSE_TOPIC = tracker_pose_topic(PSM)
TRACKER_OVERLAY_TOPIC = tracker_overlay_topic(PSM)
TRACKER_POSE_COV_TOPIC = tracker_pose_cov_topic(PSM)
TRACKER_STATUS_TOPIC = tracker_status_topic(PSM)

# The second instrument's topics (bimanual scenarios, ``arms: [PSM1, PSM2]``): its joint
# states, its truth and visibility mask, the tracker's estimates of it.
PSM2_RECORDED_TOPICS = (
    measured_js_topic(PSM2), jaw_measured_js_topic(PSM2), truth_marker_pose_topic(PSM2),
    truth_tool_tip_pose_topic(PSM2), truth_marker_mask_topic(PSM2),
    f'{truth_marker_mask_topic(PSM2)}{COMPRESSED_SUFFIX}', tracker_pose_topic(PSM2),
    tracker_pose_cov_topic(PSM2), tracker_status_topic(PSM2),
)

MARKER_SITE = site_name(PSM, 'marker')
TOOL_TIP_SITE = site_name(PSM, 'tool_tip')
RCM_SITE = site_name(PSM, 'rcm')

# What the recorder records by default: everything the scorer and retrack_bag need.
RECORDED_TOPICS = (
    IMAGE_TOPIC, IMAGE_COMPRESSED_TOPIC, CAMERA_INFO_TOPIC, PSM_JS_TOPIC, PSM_JAW_JS_TOPIC,
    ECM_JS_TOPIC,
    LEFT_IMAGE_TOPIC, LEFT_CAMERA_INFO_TOPIC, RIGHT_IMAGE_TOPIC, RIGHT_CAMERA_INFO_TOPIC,
    TRUTH_MARKER_POSE_TOPIC, TRUTH_TOOL_TIP_POSE_TOPIC, TRUTH_MARKER_MASK_TOPIC,
    TRUTH_MARKER_MASK_COMPRESSED_TOPIC,
    TRACKER_POSE_TOPIC, TRACKER_POSE_COV_TOPIC, TRACKER_STATUS_TOPIC, DIAGNOSTICS_TOPIC,
    CLOCK_TOPIC,
) + PSM2_RECORDED_TOPICS
