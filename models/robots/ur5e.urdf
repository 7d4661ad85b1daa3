<?xml version="1.0"?>
<!--
  Universal Robots UR5e for forewarn, written for this project from published numbers.

  Kinematics: the DH table Universal Robots publishes for the e-Series ("DH parameters for
  calculations of kinematics and dynamics", UR support article; UR5e row):
    d1 = 0.1625, a2 = -0.425, a3 = -0.3922, d4 = 0.1333, d5 = 0.0997, d6 = 0.0996 (m),
  laid out in the link frames of the ROS-Industrial UR description (base_link, shoulder_link,
  ..., wrist_3_link, flange, tool0; `base` is the controller's base frame, base_link turned by
  pi about z), so that the joint angles are the controller's. The same robot as the DH file
  models/robots/ur5e.toml: tests/it/urdf.rs checks both agree within 0.1 mm over 10,000 random
  configurations.
  Limits: UR5e technical specification, every joint +-360 deg, 180 deg/s.
  Collision: the capsules of models/robots/ur5e.toml (estimated from the e-Series outline
  drawings, each rounded up by 1-2 cm; the tool capsule assumes a 0.15 m gripper), expressed in
  these link frames. `<capsule>` is the capsule primitive of urdf-rs (and SDFormat); a parser
  that lacks it sees no collision geometry. Estimates, not CAD: widen, never narrow.
  Stopping data, mounting in the cell and tool: ur5e.forewarn.toml beside this file.
-->
<robot name="ur5e">
  <link name="base_link"/>
  <link name="base_link_inertia"/>
  <link name="shoulder_link">
    <!-- base column and shoulder housing -->
    <collision name="base_shoulder">
      <origin xyz="0 -0.03 -0.08125" rpy="0.35370314608112132 0 0"/>
      <geometry><capsule radius="0.09" length="0.17322312201319998"/></geometry>
    </collision>
  </link>
  <link name="upper_arm_link">
    <!-- shoulder-lift axis to elbow axis, 0.138 m along the joint axes -->
    <collision name="upper_arm">
      <origin xyz="-0.2125 0 0.138" rpy="0 -1.5707963267948966 0"/>
      <geometry><capsule radius="0.075" length="0.425"/></geometry>
    </collision>
  </link>
  <link name="forearm_link">
    <!-- elbow axis to wrist-1 axis -->
    <collision name="forearm">
      <origin xyz="-0.1961 0 0.01" rpy="0 -1.5707963267948966 0"/>
      <geometry><capsule radius="0.065" length="0.3922"/></geometry>
    </collision>
    <!-- wrist 1 housing, along the wrist-1 axis up to the wrist-2 axis -->
    <collision name="wrist_1">
      <origin xyz="-0.3922 0 0.06165" rpy="0 0 0"/>
      <geometry><capsule radius="0.06" length="0.1433"/></geometry>
    </collision>
  </link>
  <link name="wrist_1_link">
    <!-- wrist 2 housing, along the wrist-2 axis up to the wrist-3 axis -->
    <collision name="wrist_2">
      <origin xyz="0 -0.03485 0" rpy="1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.06" length="0.1297"/></geometry>
    </collision>
  </link>
  <link name="wrist_2_link"/>
  <link name="wrist_3_link">
    <!-- wrist 3, flange and a 0.15 m gripper, up to the tool centre point -->
    <collision name="wrist_3_tool">
      <origin xyz="0 0 0.0252" rpy="0 0 0"/>
      <geometry><capsule radius="0.05" length="0.2496"/></geometry>
    </collision>
  </link>
  <link name="flange"/>
  <link name="tool0"/>
  <link name="base"/>

  <joint name="base_link-base_link_inertia" type="fixed">
    <parent link="base_link"/><child link="base_link_inertia"/>
    <origin xyz="0 0 0" rpy="0 0 3.141592653589793"/>
  </joint>
  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link_inertia"/><child link="shoulder_link"/>
    <origin xyz="0 0 0.1625" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="150" velocity="3.141592653589793"/>
  </joint>
  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/><child link="upper_arm_link"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="150" velocity="3.141592653589793"/>
  </joint>
  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/><child link="forearm_link"/>
    <origin xyz="-0.425 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="150" velocity="3.141592653589793"/>
  </joint>
  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/><child link="wrist_1_link"/>
    <origin xyz="-0.3922 0 0.1333" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28" velocity="3.141592653589793"/>
  </joint>
  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/><child link="wrist_2_link"/>
    <origin xyz="0 -0.0997 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28" velocity="3.141592653589793"/>
  </joint>
  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link"/><child link="wrist_3_link"/>
    <origin xyz="0 0.0996 0" rpy="1.5707963267948966 3.141592653589793 3.141592653589793"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="28" velocity="3.141592653589793"/>
  </joint>
  <joint name="wrist_3-flange" type="fixed">
    <parent link="wrist_3_link"/><child link="flange"/>
    <origin xyz="0 0 0" rpy="0 -1.5707963267948966 -1.5707963267948966"/>
  </joint>
  <joint name="flange-tool0" type="fixed">
    <parent link="flange"/><child link="tool0"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 1.5707963267948966"/>
  </joint>
  <joint name="base_link-base_fixed_joint" type="fixed">
    <parent link="base_link"/><child link="base"/>
    <origin xyz="0 0 0" rpy="0 0 3.141592653589793"/>
  </joint>
</robot>
