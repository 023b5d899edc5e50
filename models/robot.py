"""The iCub-like upper body: its dimensions, the SDFormat generator, and where it stands.

The robot is built from primitives (Drake reads no STL/DAE): a fixed torso, a head with two optical
eye frames, and two mirrored 7-DOF arms with the iCub's joint structure and joint limits (shoulder
pitch, roll, yaw; elbow; wrist pronosupination, pitch, yaw). Link lengths are the iCub's scaled by
``SCALE`` so that the paper's workspace (docs/scene-format.md) lies in reach; see models/README.md.

Frames (metres, Drake's world W: X to the robot's right, Y away from the robot, Z up, the table top
at Z = 0). The SDF model frame is placed at the world origin, so every pose in the SDF is a world
pose at the zero configuration (arms hanging, palms facing the body).

Regenerate the SDF after changing a number here:  ``python -m models.robot``
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

MODELS_DIR = Path(__file__).resolve().parent
PACKAGE_NAME = "relaff_models"
ROBOT_SDF = MODELS_DIR / "robot" / "icub_like.sdf"
ROBOT_URL = f"package://{PACKAGE_NAME}/robot/icub_like.sdf"
ROBOT_MODEL_NAME = "robot"

# iCub link lengths (m) and the scale that puts the paper's workspace in reach (README).
ICUB_UPPER_ARM_M = 0.152
ICUB_FOREARM_M = 0.137
ICUB_HAND_M = 0.0625
SCALE = 2.2
UPPER_ARM_M = ICUB_UPPER_ARM_M * SCALE
FOREARM_M = ICUB_FOREARM_M * SCALE
HAND_M = ICUB_HAND_M * SCALE
HAND_WIDTH_M = 0.06
HAND_THICKNESS_M = 0.02

# Placement (world, m): the shoulder centres, and the point between the eyes (it matches the head
# that diagrams/cameras.py recommends: table (0, -5, 55) cm, looking 55 degrees down).
SHOULDER_HALF_WIDTH_M = 0.10
SHOULDER_Y_M = -0.06
SHOULDER_Z_M = 0.32
EYES_MIDPOINT_W = (0.0, -0.05, 0.55)
EYE_PITCH_DEG = 55.0
EYE_BASELINE_M = 0.068

ARMS = ("left", "right")
JOINT_SUFFIXES = (
    "shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow",
    "wrist_prosup", "wrist_pitch", "wrist_yaw",
)
# Public iCub joint limits, degrees (the same for both arms).
JOINT_LIMITS_DEG = {
    "shoulder_pitch": (-95.5, 10.0),
    "shoulder_roll": (0.0, 160.8),
    "shoulder_yaw": (-37.0, 80.0),
    "elbow": (15.0, 106.0),
    "wrist_prosup": (-60.0, 60.0),
    "wrist_pitch": (-80.0, 25.0),
    "wrist_yaw": (-20.0, 25.0),
}
# Joint axes of the right arm at the zero configuration (world). The left arm is the mirror image
# in the YZ plane: a rotation axis a mirrors to (a_x, -a_y, -a_z), so equal joint angles give
# mirrored postures. Signs follow the iCub: negative shoulder pitch lifts the arm forward, positive
# roll abducts, positive elbow flexes the forearm forward, negative wrist pitch flexes towards the palm.
_RIGHT_AXES = {
    "shoulder_pitch": (-1, 0, 0),
    "shoulder_roll": (0, -1, 0),
    "shoulder_yaw": (0, 0, 1),
    "elbow": (1, 0, 0),
    "wrist_prosup": (0, 0, 1),
    "wrist_pitch": (0, -1, 0),
    "wrist_yaw": (1, 0, 0),
}
# Actuation: effort limits (N m) and the plant's PD gains (tracked with gravity compensation).
EFFORT_LIMIT_NM = 60.0
PD_P = 600.0
PD_D = 30.0
JOINT_DAMPING = 0.5

# Link masses (kg): a light plastic-and-aluminium arm, roughly the iCub's scaled by SCALE.
UPPER_ARM_KG = 0.9
FOREARM_KG = 0.6
HAND_KG = 0.25
SMALL_LINK_KG = 0.05

# Contact material (friction is set here: the SDF parser otherwise gives 1.0).
HAND_MU = (0.6, 0.6)
HYDROELASTIC_MODULUS = 1e7
RESOLUTION_HINT_M = 0.01
RELAXATION_TIME_S = 0.01


def joint_names(arm: str) -> list[str]:
    """The seven joint names of one arm, shoulder to wrist."""
    return [f"{arm[0]}_{s}" for s in JOINT_SUFFIXES]


def hand_body(arm: str) -> str:
    return f"{arm[0]}_hand"


def palm_normal_H(arm: str) -> np.ndarray:
    """Unit normal of the palm in the hand frame (the palm faces the body at the zero posture)."""
    return np.array([-1.0, 0.0, 0.0]) if arm == "right" else np.array([1.0, 0.0, 0.0])


FINGER_AXIS_H = np.array([0.0, 0.0, -1.0])  # from the wrist to the finger tips, hand frame
# The point of the paddle that touches the object: on a face, 3 cm from the finger tips.
CONTACT_FROM_WRIST_M = HAND_M - 0.03


def contact_normal_H(arm: str, kind: str) -> np.ndarray:
    """Outward normal (hand frame) of the paddle face that meets the object.

    Taps strike with the palm; pushes with the back of the hand. With the iCub's wrist limits
    (extension only 25 degrees) a palm cannot face away from the robot near the table, but the back
    of a slightly flexed hand can: that is the iCub's own pushing posture.
    """
    if kind not in ("tap", "push"):
        raise ValueError(f"unknown action kind {kind!r}")
    n = palm_normal_H(arm)
    return n if kind == "tap" else -n


def contact_point_H(arm: str, kind: str) -> np.ndarray:
    """The hand's contact point C in the hand frame H (p_HC, metres), on the face of ``kind``."""
    return contact_normal_H(arm, kind) * (HAND_THICKNESS_M / 2) + FINGER_AXIS_H * CONTACT_FROM_WRIST_M


def _axis(arm: str, joint: str) -> tuple[float, float, float]:
    ax, ay, az = _RIGHT_AXES[joint]
    return (ax, ay, az) if arm == "right" else (ax, -ay, -az)


def _shoulder_W(arm: str) -> np.ndarray:
    side = 1.0 if arm == "right" else -1.0  # the right arm is at world +X
    return np.array([side * SHOULDER_HALF_WIDTH_M, SHOULDER_Y_M, SHOULDER_Z_M])


# --- SDF text -------------------------------------------------------------------------------------

def _f(v) -> str:
    return " ".join(f"{float(x):.6g}" for x in v)


def _inertial(mass: float, ixx: float, iyy: float, izz: float, com=(0, 0, 0)) -> str:
    return (f"<inertial><pose>{_f(com)} 0 0 0</pose><mass>{mass:.6g}</mass><inertia>"
            f"<ixx>{ixx:.6g}</ixx><iyy>{iyy:.6g}</iyy><izz>{izz:.6g}</izz>"
            "<ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia></inertial>")


def _cylinder_z(mass: float, r: float, length: float) -> str:
    """Inertia of a solid cylinder along -Z from the link origin."""
    i_perp = mass * (3 * r * r + length * length) / 12.0
    return _inertial(mass, i_perp, i_perp, mass * r * r / 2.0, com=(0, 0, -length / 2))


def _visual(name: str, geometry: str, rgba, pose=(0, 0, 0, 0, 0, 0)) -> str:
    return (f"<visual name='{name}'><pose>{_f(pose)}</pose><geometry>{geometry}</geometry>"
            f"<material><diffuse>{_f(rgba)}</diffuse><ambient>{_f(rgba)}</ambient></material></visual>")


ROBOT_WHITE = (0.92, 0.92, 0.9, 1.0)
ROBOT_GREY = (0.35, 0.35, 0.38, 1.0)


def _link(name: str, pose_W, body: str) -> str:
    return f"<link name='{name}'><pose>{_f(pose_W)} 0 0 0</pose>{body}</link>"


def _joint(arm: str, suffix: str, parent: str, child: str) -> str:
    lo, hi = JOINT_LIMITS_DEG[suffix]
    return (
        f"<joint name='{arm[0]}_{suffix}' type='revolute'><parent>{parent}</parent><child>{child}</child>"
        f"<axis><xyz expressed_in='__model__'>{_f(_axis(arm, suffix))}</xyz>"
        f"<limit><lower>{math.radians(lo):.6f}</lower><upper>{math.radians(hi):.6f}</upper>"
        f"<effort>{EFFORT_LIMIT_NM}</effort></limit>"
        f"<dynamics><damping>{JOINT_DAMPING}</damping></dynamics></axis>"
        f"<drake:controller_gains p='{PD_P}' d='{PD_D}'/></joint>"
    )


def _hand_collision(arm: str) -> str:
    n = palm_normal_H(arm)
    size = (HAND_THICKNESS_M, HAND_WIDTH_M, HAND_M)
    box = f"<box><size>{_f(size)}</size></box>"
    props = (
        "<drake:proximity_properties><drake:compliant_hydroelastic/>"
        f"<drake:hydroelastic_modulus>{HYDROELASTIC_MODULUS:g}</drake:hydroelastic_modulus>"
        f"<drake:mesh_resolution_hint>{RESOLUTION_HINT_M}</drake:mesh_resolution_hint>"
        f"<drake:relaxation_time>{RELAXATION_TIME_S}</drake:relaxation_time>"
        f"<drake:mu_dynamic>{HAND_MU[0]}</drake:mu_dynamic><drake:mu_static>{HAND_MU[1]}</drake:mu_static>"
        "</drake:proximity_properties>"
    )
    pose = (0, 0, -HAND_M / 2, 0, 0, 0)
    vis = _visual("paddle", box, ROBOT_GREY, pose)
    # A thin coloured strip on the palm side, so a viewer can tell palm from back.
    strip = _visual("palm", f"<box><size>0.002 {HAND_WIDTH_M * 0.8:.4g} {HAND_M * 0.8:.4g}</size></box>",
                    (0.9, 0.75, 0.6, 1.0), (n[0] * HAND_THICKNESS_M / 2, 0, -HAND_M / 2, 0, 0, 0))
    col = f"<collision name='paddle'><pose>{_f(pose)}</pose><geometry>{box}</geometry>{props}</collision>"
    return vis + strip + col


def _arm(arm: str) -> str:
    s = _shoulder_W(arm)
    elbow = s + np.array([0, 0, -UPPER_ARM_M])
    wrist = elbow + np.array([0, 0, -FOREARM_M])
    small = _inertial(SMALL_LINK_KG, 1e-4, 1e-4, 1e-4)
    a = arm[0]
    parts = [
        _link(f"{a}_shoulder_1", s, small + _visual("v", "<sphere><radius>0.045</radius></sphere>", ROBOT_GREY)),
        _link(f"{a}_shoulder_2", s, small),
        _link(f"{a}_upper_arm", s, _cylinder_z(UPPER_ARM_KG, 0.035, UPPER_ARM_M) + _visual(
            "v", f"<cylinder><radius>0.035</radius><length>{UPPER_ARM_M:.4g}</length></cylinder>",
            ROBOT_WHITE, (0, 0, -UPPER_ARM_M / 2, 0, 0, 0))),
        _link(f"{a}_forearm", elbow, _cylinder_z(FOREARM_KG, 0.028, FOREARM_M) + _visual(
            "v", f"<cylinder><radius>0.028</radius><length>{FOREARM_M:.4g}</length></cylinder>",
            ROBOT_WHITE, (0, 0, -FOREARM_M / 2, 0, 0, 0)) + _visual(
            "elbow", "<sphere><radius>0.035</radius></sphere>", ROBOT_GREY)),
        _link(f"{a}_wrist_1", wrist, small),
        _link(f"{a}_wrist_2", wrist, small),
        _link(f"{a}_hand", wrist, _inertial(
            HAND_KG, HAND_KG * HAND_M ** 2 / 12, HAND_KG * HAND_M ** 2 / 12, HAND_KG * HAND_WIDTH_M ** 2 / 12,
            com=(0, 0, -HAND_M / 2)) + _hand_collision(arm)),
    ]
    chain = ["torso", f"{a}_shoulder_1", f"{a}_shoulder_2", f"{a}_upper_arm", f"{a}_forearm",
             f"{a}_wrist_1", f"{a}_wrist_2", f"{a}_hand"]
    for suffix, parent, child in zip(JOINT_SUFFIXES, chain[:-1], chain[1:]):
        parts.append(_joint(arm, suffix, parent, child))
    return "\n    ".join(parts)


def eye_rotation_W(pitch_deg: float = EYE_PITCH_DEG) -> np.ndarray:
    """R_WC (3x3) of an optical eye frame looking away from the robot, ``pitch_deg`` below the
    horizontal: +z out of the lens, +x image right = world +X, +y image down. The eye frames of this
    model and diagrams/cameras.eye_poses_from_head (the rig without a robot) both use it."""
    p = math.radians(pitch_deg)
    z_C = np.array([0.0, math.cos(p), -math.sin(p)])
    x_C = np.array([1.0, 0.0, 0.0])
    y_C = np.cross(z_C, x_C)
    return np.column_stack([x_C, y_C, z_C])


def _eye_frames() -> str:
    """Optical eye frames (+z out of the lens, +x image right = world +X, +y image down)."""
    from_head = []
    R = eye_rotation_W()
    # SDF rpy: R = Rz(yaw) Ry(pitch) Rx(roll).
    pitch = math.asin(-R[2, 0])
    roll = math.atan2(R[2, 1], R[2, 2])
    yaw = math.atan2(R[1, 0], R[0, 0])
    for name, side in (("left_eye", -1.0), ("right_eye", 1.0)):  # the left eye is at world -X
        xyz = (side * EYE_BASELINE_M / 2, 0.0, 0.0)
        from_head.append(
            f"<frame name='{name}' attached_to='head'><pose relative_to='head'>{_f(xyz)} "
            f"{roll:.6f} {pitch:.6f} {yaw:.6f}</pose></frame>")
    return "\n    ".join(from_head)


def robot_sdf_text() -> str:
    """The whole robot model as SDFormat text."""
    torso_top = SHOULDER_Z_M + 0.04
    torso_h = torso_top + 0.2  # the torso reaches below the table top, hidden behind its edge
    torso_w = 2 * SHOULDER_HALF_WIDTH_M - 0.09
    torso = _link("torso", (0, SHOULDER_Y_M, 0), _inertial(10.0, 0.5, 0.5, 0.5) + _visual(
        "v", f"<box><size>{torso_w:.4g} 0.12 {torso_h:.4g}</size></box>", ROBOT_WHITE,
        (0, -0.02, torso_top - torso_h / 2, 0, 0, 0)))
    head_W = np.array(EYES_MIDPOINT_W)
    # The head's shell sits behind the eyes (the cameras look out from the eye frames' origins, which
    # must lie outside every visual); small dark eye balls just behind each eye frame.
    head = _link("head", head_W, _inertial(1.0, 0.01, 0.01, 0.01) + _visual(
        "v", "<sphere><radius>0.07</radius></sphere>", ROBOT_WHITE, (0, -0.10, 0.0, 0, 0, 0)) + "".join(
        _visual(f"{n}_ball", "<sphere><radius>0.015</radius></sphere>", (0.1, 0.1, 0.1, 1.0),
                (sx * EYE_BASELINE_M / 2, -0.02, 0, 0, 0, 0)) for n, sx in (("l", -1), ("r", 1))) + _visual(
        "neck", f"<cylinder><radius>0.03</radius><length>{head_W[2] - torso_top:.4g}</length></cylinder>",
        ROBOT_GREY, (0, -0.10, -(head_W[2] - torso_top) / 2, 0, 0, 0)))
    body = "\n    ".join([
        torso,
        "<joint name='torso_weld' type='fixed'><parent>world</parent><child>torso</child></joint>",
        head,
        "<joint name='neck_fixed' type='fixed'><parent>torso</parent><child>head</child></joint>",
        _eye_frames(),
        _arm("left"),
        _arm("right"),
    ])
    return (
        "<?xml version='1.0'?>\n"
        "<!-- Generated by `python -m models.robot` from models/robot.py: edit the numbers there. -->\n"
        "<sdf version='1.9' xmlns:drake='http://drake.mit.edu'>\n"
        f"  <model name='{ROBOT_MODEL_NAME}'>\n    {body}\n  </model>\n</sdf>\n"
    )


def write_robot_sdf(path: Path = ROBOT_SDF) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(robot_sdf_text())
    return path


if __name__ == "__main__":
    print(f"wrote {write_robot_sdf()}")
