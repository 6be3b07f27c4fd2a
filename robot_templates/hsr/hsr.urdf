<?xml version="1.0"?>
<!-- A simplified Toyota HSR-B (hsrb4s) built from boxes and cylinders only.
     HSR kinematics after Toyota's hsrb_description (BSD-3-Clause-Clear); geometry is our own.
     The omni base is modelled as base_x/base_y (prismatic) and base_yaw (revolute) joints, the
     names HSR software calls odom_x, odom_y, odom_t. See README.md for the derivation. -->
<robot name="hsrb_simplified">
  <mujoco>
    <compiler discardvisual="false" fusestatic="false" balanceinertia="true"/>
  </mujoco>

  <material name="white"><color rgba="0.92 0.92 0.92 1"/></material>
  <material name="dark"><color rgba="0.15 0.15 0.18 1"/></material>
  <material name="grey"><color rgba="0.55 0.55 0.6 1"/></material>

  <link name="world"/>
  <link name="base_x_link">
    <inertial><mass value="0.5"/><inertia ixx="0.001" iyy="0.001" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <link name="base_y_link">
    <inertial><mass value="0.5"/><inertia ixx="0.001" iyy="0.001" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <link name="base_footprint">
    <inertial><mass value="0.5"/><inertia ixx="0.001" iyy="0.001" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="base_x_joint" type="prismatic">
    <parent link="world"/><child link="base_x_link"/><axis xyz="1 0 0"/>
    <limit lower="-20" upper="20" effort="1000" velocity="0.22"/>
  </joint>
  <joint name="base_y_joint" type="prismatic">
    <parent link="base_x_link"/><child link="base_y_link"/><axis xyz="0 1 0"/>
    <limit lower="-20" upper="20" effort="1000" velocity="0.22"/>
  </joint>
  <joint name="base_yaw_joint" type="revolute">
    <parent link="base_y_link"/><child link="base_footprint"/><axis xyz="0 0 1"/>
    <limit lower="-6.3" upper="6.3" effort="1000" velocity="1.8"/>
  </joint>

  <!-- Base shell: diameter 0.45 m, z 0.024-0.229; the body column reaches z 0.7175. -->
  <link name="base_link">
    <inertial><origin xyz="0 0 0.15"/><mass value="11.0"/><inertia ixx="0.3" iyy="0.3" izz="0.3" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.1265"/><geometry><cylinder radius="0.225" length="0.205"/></geometry><material name="white"/></visual>
    <collision><origin xyz="0 0 0.1265"/><geometry><cylinder radius="0.225" length="0.205"/></geometry></collision>
    <visual><origin xyz="-0.06 0 0.4735"/><geometry><box size="0.16 0.24 0.488"/></geometry><material name="white"/></visual>
    <collision><origin xyz="-0.06 0 0.4735"/><geometry><box size="0.16 0.24 0.488"/></geometry></collision>
  </link>
  <joint name="base_footprint_joint" type="fixed">
    <parent link="base_footprint"/><child link="base_link"/><origin xyz="0 0 0"/>
  </joint>

  <link name="torso_lift_link">
    <inertial><origin xyz="0 0 -0.05"/><mass value="2.0"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="-0.06 0 -0.02"/><geometry><box size="0.12 0.16 0.07"/></geometry><material name="dark"/></visual>
    <collision><origin xyz="-0.06 0 -0.02"/><geometry><box size="0.12 0.16 0.07"/></geometry></collision>
  </link>
  <joint name="torso_lift_joint" type="prismatic">
    <parent link="base_link"/><child link="torso_lift_link"/><origin xyz="0 0 0.752"/><axis xyz="0 0 1"/>
    <limit lower="0" upper="0.345" effort="100" velocity="0.1"/>
    <mimic joint="arm_lift_joint" multiplier="0.5" offset="0"/>
  </joint>

  <link name="head_pan_link">
    <inertial><mass value="0.5"/><inertia ixx="0.001" iyy="0.001" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="head_pan_joint" type="revolute">
    <parent link="torso_lift_link"/><child link="head_pan_link"/><origin xyz="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.84" upper="1.75" effort="10" velocity="1.0"/>
  </joint>

  <!-- Head: its top is 0.25 m above head_tilt_link; the Xtion sits on top, behind its optical frame. -->
  <link name="head_tilt_link">
    <inertial><origin xyz="0 0 0.1"/><mass value="1.5"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="-0.03 0 0.09"/><geometry><box size="0.16 0.22 0.16"/></geometry><material name="white"/></visual>
    <collision><origin xyz="-0.03 0 0.09"/><geometry><box size="0.16 0.22 0.16"/></geometry></collision>
    <visual><origin xyz="-0.105 0.022 0.215"/><geometry><box size="0.04 0.18 0.035"/></geometry><material name="dark"/></visual>
    <collision><origin xyz="-0.105 0.022 0.215"/><geometry><box size="0.04 0.18 0.035"/></geometry></collision>
  </link>
  <joint name="head_tilt_joint" type="revolute">
    <parent link="head_pan_link"/><child link="head_tilt_link"/><origin xyz="0.02 0 0"/><axis xyz="0 -1 0"/>
    <limit lower="-1.57" upper="0.52" effort="10" velocity="1.0"/>
  </joint>

  <link name="head_rgbd_sensor_link">
    <inertial><mass value="0.05"/><inertia ixx="0.0001" iyy="0.0001" izz="0.0001" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="head_rgbd_sensor_joint" type="fixed">
    <parent link="head_tilt_link"/><child link="head_rgbd_sensor_link"/>
    <origin xyz="-0.079796 0.022 0.215172" rpy="-1.5707963 0 -1.5707963"/>
  </joint>

  <link name="arm_lift_link">
    <inertial><origin xyz="0.1 0.05 0"/><mass value="1.0"/><inertia ixx="0.005" iyy="0.005" izz="0.005" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.1 0.05 0"/><geometry><box size="0.12 0.12 0.1"/></geometry><material name="white"/></visual>
    <collision><origin xyz="0.1 0.05 0"/><geometry><box size="0.12 0.12 0.1"/></geometry></collision>
  </link>
  <joint name="arm_lift_joint" type="prismatic">
    <parent link="base_link"/><child link="arm_lift_link"/><origin xyz="0 0 0.340"/><axis xyz="0 0 1"/>
    <limit lower="0" upper="0.69" effort="300" velocity="0.2"/>
  </joint>

  <link name="arm_flex_link">
    <inertial><origin xyz="0 0 0.17"/><mass value="1.0"/><inertia ixx="0.01" iyy="0.01" izz="0.002" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.17"/><geometry><box size="0.08 0.08 0.30"/></geometry><material name="white"/></visual>
    <collision><origin xyz="0 0 0.17"/><geometry><box size="0.08 0.08 0.30"/></geometry></collision>
  </link>
  <joint name="arm_flex_joint" type="revolute">
    <parent link="arm_lift_link"/><child link="arm_flex_link"/><origin xyz="0.141 0.078 0"/><axis xyz="0 -1 0"/>
    <limit lower="-2.62" upper="0" effort="100" velocity="1.2"/>
  </joint>

  <link name="arm_roll_link">
    <inertial><mass value="0.3"/><inertia ixx="0.001" iyy="0.001" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="arm_roll_joint" type="revolute">
    <parent link="arm_flex_link"/><child link="arm_roll_link"/><origin xyz="0.005 0 0.345"/><axis xyz="0 0 1"/>
    <limit lower="-2.09" upper="3.84" effort="10" velocity="2.0"/>
  </joint>

  <link name="wrist_flex_link">
    <inertial><mass value="0.3"/><inertia ixx="0.001" iyy="0.001" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="wrist_flex_joint" type="revolute">
    <parent link="arm_roll_link"/><child link="wrist_flex_link"/><origin xyz="0 0 0"/><axis xyz="0 -1 0"/>
    <limit lower="-1.92" upper="1.22" effort="10" velocity="1.5"/>
  </joint>

  <link name="wrist_roll_link">
    <inertial><origin xyz="0 0 0.06"/><mass value="0.4"/><inertia ixx="0.001" iyy="0.001" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.065"/><geometry><cylinder radius="0.035" length="0.1"/></geometry><material name="grey"/></visual>
    <collision><origin xyz="0 0 0.065"/><geometry><cylinder radius="0.035" length="0.1"/></geometry></collision>
  </link>
  <joint name="wrist_roll_joint" type="revolute">
    <parent link="wrist_flex_link"/><child link="wrist_roll_link"/><origin xyz="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1.92" upper="3.67" effort="10" velocity="1.5"/>
  </joint>

  <!-- +z of hand_palm_link is the approach direction. -->
  <link name="hand_palm_link">
    <inertial><origin xyz="0 0 -0.01"/><mass value="0.3"/><inertia ixx="0.0005" iyy="0.0005" izz="0.0005" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 -0.01"/><geometry><box size="0.05 0.17 0.03"/></geometry><material name="dark"/></visual>
    <collision><origin xyz="0 0 -0.01"/><geometry><box size="0.05 0.17 0.03"/></geometry></collision>
  </link>
  <joint name="hand_palm_joint" type="fixed">
    <parent link="wrist_roll_link"/><child link="hand_palm_link"/><origin xyz="0.012 0 0.1405" rpy="0 0 3.1415927"/>
  </joint>

  <!-- A parallel gripper: two fingers sliding along the palm's y axis; the right one mirrors the left. -->
  <link name="hand_l_finger_link">
    <inertial><origin xyz="0 0 0.05"/><mass value="0.05"/><inertia ixx="0.0001" iyy="0.0001" izz="0.0001" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0.006 0.05"/><geometry><box size="0.03 0.012 0.08"/></geometry><material name="grey"/></visual>
    <collision><origin xyz="0 0.006 0.05"/><geometry><box size="0.03 0.012 0.08"/></geometry></collision>
  </link>
  <joint name="hand_l_finger_joint" type="prismatic">
    <parent link="hand_palm_link"/><child link="hand_l_finger_link"/><origin xyz="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="0.0" upper="0.07" effort="50" velocity="0.2"/>
  </joint>
  <link name="hand_r_finger_link">
    <inertial><origin xyz="0 0 0.05"/><mass value="0.05"/><inertia ixx="0.0001" iyy="0.0001" izz="0.0001" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 -0.006 0.05"/><geometry><box size="0.03 0.012 0.08"/></geometry><material name="grey"/></visual>
    <collision><origin xyz="0 -0.006 0.05"/><geometry><box size="0.03 0.012 0.08"/></geometry></collision>
  </link>
  <joint name="hand_r_finger_joint" type="prismatic">
    <parent link="hand_palm_link"/><child link="hand_r_finger_link"/><origin xyz="0 0 0"/><axis xyz="0 -1 0"/>
    <limit lower="0.0" upper="0.07" effort="50" velocity="0.2"/>
    <mimic joint="hand_l_finger_joint" multiplier="1" offset="0"/>
  </joint>

  <!-- The grasp point, 0.075 m in front of the palm. -->
  <link name="hand_grasp_frame"/>
  <joint name="hand_grasp_frame_joint" type="fixed">
    <parent link="hand_palm_link"/><child link="hand_grasp_frame"/><origin xyz="0 0 0.075"/>
  </joint>
</robot>
