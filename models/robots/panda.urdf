<?xml version="1.0"?>
<!--
  Franka Emika Panda (7 joints) with the Franka Hand, for forewarn, written for this project
  from published numbers.

  Kinematics: Franka's published kinematic parameters (Franka Control Interface documentation,
  "Robot and interface specifications": modified DH a4 = 0.0825, a5 = -0.0825, a7 = 0.088,
  d1 = 0.333, d3 = 0.316, d5 = 0.384, flange d = 0.107 m), laid out in the link frames of
  Franka's own description (panda_link0 ... panda_link8, panda_hand turned by -pi/4 about the
  flange axis, fingers 0.0584 m and the TCP 0.1034 m below the hand's flange face).
  Limits: the same specification: position limits per joint (below), velocity 2.175 rad/s
  (joints 1-4) and 2.61 rad/s (joints 5-7).
  Fingers: prismatic on the robot (0 to 0.04 m each). forewarn takes revolute joints only, so
  here they are fixed links whose boxes cover the whole finger travel (closed to fully open).
  Collision: capsules, a cylinder and boxes estimated from Franka's outline drawing (link housings
  ~120-130 mm, the hand 0.21 m wide), each radius rounded up by 1-2 cm. The column of link 1 is
  on its own axis and so carried by link 0 (it does not move with joint 1). `<capsule>` is the
  capsule primitive of urdf-rs (and SDFormat). Estimates, not CAD: widen, never narrow.
  Stopping data, mounting in the cell and tool: panda.forewarn.toml beside this file.
-->
<robot name="panda">
  <link name="panda_link0">
    <collision name="base">
      <origin xyz="-0.04 0 0.06" rpy="0 0 0"/>
      <geometry><box size="0.26 0.20 0.12"/></geometry>
    </collision>
    <collision name="column">
      <origin xyz="0 0 0.21" rpy="0 0 0"/>
      <geometry><cylinder radius="0.085" length="0.24"/></geometry>
    </collision>
  </link>
  <link name="panda_link1">
    <!-- joint 2 housing, along the joint-2 axis -->
    <collision name="shoulder">
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.08" length="0.10"/></geometry>
    </collision>
  </link>
  <link name="panda_link2">
    <!-- upper arm, joint 2 to joint 3 (on the joint-3 axis: it covers link 3's lower part) -->
    <collision name="upper_arm">
      <origin xyz="0 -0.158 0" rpy="1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.08" length="0.316"/></geometry>
    </collision>
  </link>
  <link name="panda_link3">
    <!-- upper arm's top and the elbow knuckle (joint 4) -->
    <collision name="elbow">
      <origin xyz="0.04125 0 -0.05" rpy="0 0.6898000447336078 0"/>
      <geometry><capsule radius="0.08" length="0.12963892162464175"/></geometry>
    </collision>
  </link>
  <link name="panda_link4">
    <!-- elbow to the forearm's start -->
    <collision name="forearm_upper">
      <origin xyz="-0.04125 0.065 0" rpy="-1.5707963267948966 0 0.5654838881548244"/>
      <geometry><capsule radius="0.08" length="0.15396834090162823"/></geometry>
    </collision>
  </link>
  <link name="panda_link5">
    <!-- forearm, on the joint-5 axis up to the wrist -->
    <collision name="forearm">
      <origin xyz="0 0 -0.13" rpy="0 0 0"/>
      <geometry><capsule radius="0.075" length="0.26"/></geometry>
    </collision>
  </link>
  <link name="panda_link6">
    <!-- wrist: joint 6 housing to the joint-7 axis -->
    <collision name="wrist">
      <origin xyz="0.044 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><capsule radius="0.075" length="0.088"/></geometry>
    </collision>
  </link>
  <link name="panda_link7">
    <!-- joint 7 housing up to the flange -->
    <collision name="flange">
      <origin xyz="0 0 0.015" rpy="0 0 0"/>
      <geometry><capsule radius="0.065" length="0.13"/></geometry>
    </collision>
  </link>
  <link name="panda_link8"/>
  <link name="panda_hand">
    <collision name="hand">
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <geometry><box size="0.07 0.21 0.08"/></geometry>
    </collision>
  </link>
  <link name="panda_leftfinger">
    <collision name="left_finger">
      <origin xyz="0 0.03 0.0275" rpy="0 0 0"/>
      <geometry><box size="0.025 0.06 0.055"/></geometry>
    </collision>
  </link>
  <link name="panda_rightfinger">
    <collision name="right_finger">
      <origin xyz="0 0.03 0.0275" rpy="0 0 0"/>
      <geometry><box size="0.025 0.06 0.055"/></geometry>
    </collision>
  </link>
  <link name="panda_hand_tcp"/>

  <joint name="panda_joint1" type="revolute">
    <parent link="panda_link0"/><child link="panda_link1"/>
    <origin xyz="0 0 0.333" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="87" velocity="2.175"/>
  </joint>
  <joint name="panda_joint2" type="revolute">
    <parent link="panda_link1"/><child link="panda_link2"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.7628" upper="1.7628" effort="87" velocity="2.175"/>
  </joint>
  <joint name="panda_joint3" type="revolute">
    <parent link="panda_link2"/><child link="panda_link3"/>
    <origin xyz="0 -0.316 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="87" velocity="2.175"/>
  </joint>
  <joint name="panda_joint4" type="revolute">
    <parent link="panda_link3"/><child link="panda_link4"/>
    <origin xyz="0.0825 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0718" upper="-0.0698" effort="87" velocity="2.175"/>
  </joint>
  <joint name="panda_joint5" type="revolute">
    <parent link="panda_link4"/><child link="panda_link5"/>
    <origin xyz="-0.0825 0.384 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="12" velocity="2.61"/>
  </joint>
  <joint name="panda_joint6" type="revolute">
    <parent link="panda_link5"/><child link="panda_link6"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.0175" upper="3.7525" effort="12" velocity="2.61"/>
  </joint>
  <joint name="panda_joint7" type="revolute">
    <parent link="panda_link6"/><child link="panda_link7"/>
    <origin xyz="0.088 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" effort="12" velocity="2.61"/>
  </joint>
  <joint name="panda_joint8" type="fixed">
    <parent link="panda_link7"/><child link="panda_link8"/>
    <origin xyz="0 0 0.107" rpy="0 0 0"/>
  </joint>
  <joint name="panda_hand_joint" type="fixed">
    <parent link="panda_link8"/><child link="panda_hand"/>
    <origin xyz="0 0 0" rpy="0 0 -0.7853981633974483"/>
  </joint>
  <joint name="panda_finger_joint1" type="fixed">
    <parent link="panda_hand"/><child link="panda_leftfinger"/>
    <origin xyz="0 0 0.0584" rpy="0 0 0"/>
  </joint>
  <joint name="panda_finger_joint2" type="fixed">
    <parent link="panda_hand"/><child link="panda_rightfinger"/>
    <origin xyz="0 0 0.0584" rpy="0 0 3.141592653589793"/>
  </joint>
  <joint name="panda_hand_tcp_joint" type="fixed">
    <parent link="panda_hand"/><child link="panda_hand_tcp"/>
    <origin xyz="0 0 0.1034" rpy="0 0 0"/>
  </joint>
</robot>
