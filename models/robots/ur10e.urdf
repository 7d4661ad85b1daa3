<?xml version="1.0"?>
<!--
  Universal Robots UR10e for forewarn, written for this project from published numbers.

  Kinematics: the DH table Universal Robots publishes for the e-Series ("DH parameters for
  calculations of kinematics and dynamics", UR support article; UR10e row):
    d1 = 0.1807, a2 = -0.6127, a3 = -0.57155, d4 = 0.17415, d5 = 0.11985, d6 = 0.11655 (m),
  laid out in the link frames of the ROS-Industrial UR description (as models/robots/ur5e.urdf).
  Limits: UR10e technical specification: every joint +-360 deg; base and shoulder 120 deg/s,
  elbow and wrists 180 deg/s.
  Collision: cylinders and a box estimated from the UR10e outline drawing (base 190 mm,
  shoulder and elbow housings ~150 mm, tubes ~130 mm, wrists ~105 mm), each radius rounded up by
  1-2 cm, lateral offsets of the upper arm (0.176 m) and forearm from the physical layout behind
  d4; the box is a 0.09 x 0.09 x 0.15 m gripper. A cylinder becomes the capsule of its axis with
  its radius (it contains the cylinder), a box the capsule of its longest axis with the
  half-diagonal of its cross-section. Estimates, not CAD: widen, never narrow.
  Stopping data, mounting in the cell and tool: ur10e.forewarn.toml beside this file.
-->
<robot name="ur10e">
  <link name="base_link"/>
  <link name="base_link_inertia"/>
  <link name="shoulder_link">
    <!-- base column (from the mounting plate) to the shoulder housing -->
    <collision name="base_shoulder">
      <origin xyz="0 -0.035 -0.09035" rpy="0.36958203930690514 0 0"/>
      <geometry><cylinder radius="0.10" length="0.1937846485147882"/></geometry>
    </collision>
  </link>
  <link name="upper_arm_link">
    <collision name="upper_arm">
      <origin xyz="-0.30635 0 0.176" rpy="0 -1.5707963267948966 0"/>
      <geometry><cylinder radius="0.085" length="0.6127"/></geometry>
    </collision>
  </link>
  <link name="forearm_link">
    <collision name="forearm">
      <origin xyz="-0.285775 0 0.01" rpy="0 -1.5707963267948966 0"/>
      <geometry><cylinder radius="0.075" length="0.57155"/></geometry>
    </collision>
    <collision name="wrist_1">
      <origin xyz="-0.57155 0 0.082075" rpy="0 0 0"/>
      <geometry><cylinder radius="0.065" length="0.18415"/></geometry>
    </collision>
  </link>
  <link name="wrist_1_link">
    <collision name="wrist_2">
      <origin xyz="0 -0.044925 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.065" length="0.14985"/></geometry>
    </collision>
  </link>
  <link name="wrist_2_link"/>
  <link name="wrist_3_link">
    <collision name="wrist_3">
      <origin xyz="0 0 -0.058275" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.11655"/></geometry>
    </collision>
  </link>
  <link name="flange"/>
  <link name="tool0"/>
  <link name="gripper">
    <collision name="gripper">
      <origin xyz="0 0 0.075" rpy="0 0 0"/>
      <geometry><box size="0.09 0.09 0.15"/></geometry>
    </collision>
  </link>
  <link name="base"/>

  <joint name="base_link-base_link_inertia" type="fixed">
    <parent link="base_link"/><child link="base_link_inertia"/>
    <origin xyz="0 0 0" rpy="0 0 3.141592653589793"/>
  </joint>
  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link_inertia"/><child link="shoulder_link"/>
    <origin xyz="0 0 0.1807" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="330" velocity="2.0943951023931953"/>
  </joint>
  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/><child link="upper_arm_link"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="330" velocity="2.0943951023931953"/>
  </joint>
  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/><child link="forearm_link"/>
    <origin xyz="-0.6127 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="150" velocity="3.141592653589793"/>
  </joint>
  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/><child link="wrist_1_link"/>
    <origin xyz="-0.57155 0 0.17415" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="56" velocity="3.141592653589793"/>
  </joint>
  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/><child link="wrist_2_link"/>
    <origin xyz="0 -0.11985 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="56" velocity="3.141592653589793"/>
  </joint>
  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link"/><child link="wrist_3_link"/>
    <origin xyz="0 0.11655 0" rpy="1.5707963267948966 3.141592653589793 3.141592653589793"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="56" velocity="3.141592653589793"/>
  </joint>
  <joint name="wrist_3-flange" type="fixed">
    <parent link="wrist_3_link"/><child link="flange"/>
    <origin xyz="0 0 0" rpy="0 -1.5707963267948966 -1.5707963267948966"/>
  </joint>
  <joint name="flange-tool0" type="fixed">
    <parent link="flange"/><child link="tool0"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 1.5707963267948966"/>
  </joint>
  <joint name="tool0-gripper" type="fixed">
    <parent link="tool0"/><child link="gripper"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <joint name="base_link-base_fixed_joint" type="fixed">
    <parent link="base_link"/><child link="base"/>
    <origin xyz="0 0 0" rpy="0 0 3.141592653589793"/>
  </joint>
</robot>
