"""Writes models/ur5/ur5.sdf from the published UR5 Denavit–Hartenberg parameters.

Run ``python models/tools/make_ur5_sdf.py`` after changing a parameter; the SDF is committed.

Each link's body frame *is* its DH frame, so forward kinematics of the model equals the DH
product exactly (tests/test_station.py checks 1e-6 m). Geometry is a stick figure: a capsule
from each joint axis to the next plus a cylinder housing around every joint axis; masses and
centres of mass are the published ones, inertias those of solid cylinders along each link.
"""

from pathlib import Path

import numpy as np

# (d, a, alpha) per joint, metres / radians: Universal Robots' published UR5 DH table.
DH = [
    (0.089159, 0.0, np.pi / 2),
    (0.0, -0.425, 0.0),
    (0.0, -0.39225, 0.0),
    (0.10915, 0.0, np.pi / 2),
    (0.09465, 0.0, -np.pi / 2),
    (0.0823, 0.0, 0.0),
]
NAMES = ["shoulder_link", "upper_arm_link", "forearm_link", "wrist_1_link", "wrist_2_link",
         "wrist_3_link"]
JOINTS = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
          "wrist_2_joint", "wrist_3_joint"]
MASS = [3.7, 8.393, 2.275, 1.219, 1.219, 0.1879]
# Centres of mass in the DH link frames (Universal Robots' published values).
COM = [(0.0, -0.02561, 0.00193), (0.2125, 0.0, 0.11336), (0.15, 0.0, 0.0265),
       (0.0, -0.0018, 0.01634), (0.0, 0.0018, 0.01634), (0.0, 0.0, -0.001159)]
# Joint limits: ±2π everywhere except the elbow (±π), 180°/s, 150 / 28 N·m.
LOWER = [-2 * np.pi, -2 * np.pi, -np.pi, -2 * np.pi, -2 * np.pi, -2 * np.pi]
UPPER = [2 * np.pi, 2 * np.pi, np.pi, 2 * np.pi, 2 * np.pi, 2 * np.pi]
VELOCITY = [np.pi] * 6
EFFORT = [150.0, 150.0, 150.0, 28.0, 28.0, 28.0]
RADIUS = [0.06, 0.054, 0.045, 0.04, 0.04, 0.04]


def dh_transform(theta, d, a, alpha):
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st],
                     [0, sa, ca, d], [0, 0, 0, 1]])


def rpy_from_matrix(R):
    pitch = np.arcsin(-np.clip(R[2, 0], -1, 1))
    if abs(np.cos(pitch)) > 1e-9:
        roll = np.arctan2(R[2, 1], R[2, 2])
        yaw = np.arctan2(R[1, 0], R[0, 0])
    else:
        roll, yaw = np.arctan2(-R[1, 2], R[1, 1]), 0.0
    return roll, pitch, yaw


def pose_str(X):
    r, p, y = rpy_from_matrix(X[:3, :3])
    t = X[:3, 3]
    return " ".join(f"{v:.9g}" for v in (*t, r, p, y))


def segment_pose(p0, p1):
    """Pose of a z-aligned cylinder/capsule spanning p0 → p1, and its length."""
    d = np.asarray(p1) - np.asarray(p0)
    length = float(np.linalg.norm(d))
    z = d / length
    x = np.cross(z, [0, 0, 1.0]) if abs(z[2]) < 0.9 else np.cross(z, [1.0, 0, 0])
    x /= np.linalg.norm(x)
    X = np.eye(4)
    X[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    X[:3, 3] = (np.asarray(p0) + np.asarray(p1)) / 2
    return X, length


def geometry(name, X, shape, visual_color):
    return f"""      <visual name="{name}_visual">
        <pose>{pose_str(X)}</pose>
        <geometry>{shape}</geometry>
        <material><diffuse>{visual_color}</diffuse></material>
      </visual>
      <collision name="{name}_collision">
        <pose>{pose_str(X)}</pose>
        <geometry>{shape}</geometry>
      </collision>
"""


def link_sdf(i, X_M_i, X_prev_i):
    """SDF of link i (1-based DH index). X_prev_i: pose of the previous DH frame in frame i."""
    name, m, com, r = NAMES[i - 1], MASS[i - 1], COM[i - 1], RADIUS[i - 1]
    body = ""
    # Capsule from the previous joint axis origin to this frame's origin (the link proper).
    p0, p1 = X_prev_i[:3, 3], np.zeros(3)
    if np.linalg.norm(p1 - p0) > 0.02:
        Xs, length = segment_pose(p0, p1)
        body += geometry(f"{name}_arm", Xs, f"<capsule><radius>{r * 0.8:.4f}</radius>"
                         f"<length>{length:.5f}</length></capsule>", "0.7 0.7 0.75 1")
    # Housing of the next joint: a cylinder about this frame's z axis.
    housing_len = 0.03 if i == 6 else 2 * r
    zc = -housing_len / 2 if i == 6 else 0.0
    X = np.eye(4)
    X[2, 3] = zc
    body += geometry(f"{name}_housing", X, f"<cylinder><radius>{r:.4f}</radius>"
                     f"<length>{housing_len:.4f}</length></cylinder>", "0.3 0.5 0.8 1")
    # Inertia: solid cylinder of the link's length, about its COM, in the link frame.
    L = max(np.linalg.norm(p1 - p0), 0.1)
    i_axial = 0.5 * m * r**2
    i_perp = m * (3 * r**2 + L**2) / 12
    return f"""    <link name="{name}">
      <pose relative_to="__model__">{pose_str(X_M_i)}</pose>
      <inertial>
        <pose>{com[0]} {com[1]} {com[2]} 0 0 0</pose>
        <mass>{m}</mass>
        <inertia><ixx>{i_perp:.6g}</ixx><iyy>{i_perp:.6g}</iyy><izz>{i_axial:.6g}</izz>
          <ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia>
      </inertial>
{body}    </link>
"""


def main():
    out = Path(__file__).resolve().parents[1] / "ur5" / "ur5.sdf"
    links, joints = [], []
    X_M_prev = np.eye(4)
    for i, (d, a, alpha) in enumerate(DH, start=1):
        X_prev_i = dh_transform(0.0, d, a, alpha)
        X_M_i = X_M_prev @ X_prev_i
        links.append(link_sdf(i, X_M_i, np.linalg.inv(X_prev_i)))
        parent = "base_link" if i == 1 else NAMES[i - 2]
        # The joint frame is the parent DH frame: joint i turns about z_{i-1}.
        joints.append(f"""    <joint name="{JOINTS[i - 1]}" type="revolute">
      <parent>{parent}</parent>
      <child>{NAMES[i - 1]}</child>
      <pose relative_to="{parent}">0 0 0 0 0 0</pose>
      <axis>
        <xyz expressed_in="{parent}">0 0 1</xyz>
        <limit><lower>{LOWER[i - 1]:.6f}</lower><upper>{UPPER[i - 1]:.6f}</upper>
          <effort>{EFFORT[i - 1]}</effort><velocity>{VELOCITY[i - 1]:.6f}</velocity></limit>
        <dynamics><damping>0.0</damping></dynamics>
      </axis>
    </joint>
""")
        X_M_prev = X_M_i
    base = """    <link name="base_link">
      <inertial><mass>4.0</mass>
        <inertia><ixx>0.0061</ixx><iyy>0.0061</iyy><izz>0.0072</izz>
          <ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia></inertial>
""" + geometry("base", np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.04], [0, 0, 0, 1.0]]),
               "<cylinder><radius>0.075</radius><length>0.08</length></cylinder>",
               "0.3 0.3 0.35 1") + "    </link>\n"
    tool = """    <frame name="tool0" attached_to="wrist_3_link">
      <pose relative_to="wrist_3_link">0 0 0 0 0 0</pose>
    </frame>
"""
    sdf = f"""<?xml version="1.0"?>
<!-- Generated by models/tools/make_ur5_sdf.py from the published UR5 DH parameters.
     Do not edit by hand. Link frames are the DH frames; tool0 is the flange (DH frame 6). -->
<sdf version="1.9">
  <model name="ur5">
{base}{''.join(links)}{''.join(joints)}{tool}    <drake:collision_filter_group name="arm">
{''.join(f'      <drake:member>{n}</drake:member>{chr(10)}' for n in ['base_link', *NAMES])}      <drake:ignored_collision_filter_group>arm</drake:ignored_collision_filter_group>
    </drake:collision_filter_group>
  </model>
</sdf>
"""
    out.write_text(sdf)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
