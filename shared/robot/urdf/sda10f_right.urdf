<?xml version="1.0"?>
<!--
  Yaskawa Motoman SDA10F, right arm (7 DOF) with a Robotiq-2F-85-like
  parallel gripper, written by hand for rummage from the published
  kinematic facts (joint offsets, rotations, axis signs and limits as in
  ros-industrial motoman_sda10f_support; no file of it was copied).

  Collision geometry is deliberately conservative: primitive shapes slightly
  larger than the real links (0.15 m diameter at the shoulder and upper arm,
  0.13 m forearm, 0.10-0.12 m at the wrist). Visual geometry is omitted.

  The torso joint is revolute in the real robot; rummage keeps it at 0 (it is
  not on the planning chain torso_link -> arm_right_link_7_t). The left arm is
  not modelled.

  Gripper: the palm is a 0.075 m x 0.085 m (x, y) block, at least the real
  Robotiq 2F-85 palm cross-section. The fingers are written at the maximum
  opening (inner faces 0.085 m apart, along the gripper's y axis); each
  finger box also covers its linkage down to the palm's base (z 0.065). The
  collision model moves them inwards per check
  (rummage_robot::collision::CollisionModel::with_opening). The grasp centre
  is 0.135 m beyond the flange along tool0's z axis.
-->
<robot name="sda10f_right">
  <link name="base_link">
    <collision>
      <!-- pedestal -->
      <origin xyz="0 0 0.525" rpy="0 0 0"/>
      <geometry><box size="0.30 0.36 1.05"/></geometry>
    </collision>
  </link>

  <joint name="torso_joint_b1" type="revolute">
    <origin xyz="0 0 1.2" rpy="0 0 0"/>
    <parent link="base_link"/>
    <child link="torso_link"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9671" upper="2.9671" effort="100" velocity="2.2689"/>
  </joint>

  <link name="torso_link">
    <collision>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><box size="0.30 0.32 0.50"/></geometry>
    </collision>
  </link>

  <joint name="arm_right_joint_1_s" type="revolute">
    <origin xyz="0.100 -0.265 0" rpy="1.5707963267948966 0 -3.141592653589793"/>
    <parent link="torso_link"/>
    <child link="arm_right_link_1_s"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.1416" upper="3.1416" effort="100" velocity="2.9671"/>
  </joint>

  <link name="arm_right_link_1_s">
    <collision>
      <!-- shoulder housing around the S axis -->
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <geometry><cylinder radius="0.08" length="0.18"/></geometry>
    </collision>
  </link>

  <joint name="arm_right_joint_2_l" type="revolute">
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
    <parent link="arm_right_link_1_s"/>
    <child link="arm_right_link_2_l"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.9199" upper="1.9199" effort="100" velocity="2.9671"/>
  </joint>

  <link name="arm_right_link_2_l">
    <collision>
      <!-- upper arm along +y, segment y in [0, 0.20] (the elbow housing covers the rest) -->
      <origin xyz="0 0.10 0" rpy="-1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.075" length="0.20"/></geometry>
    </collision>
  </link>

  <joint name="arm_right_joint_3_e" type="revolute">
    <origin xyz="0 0.360 0" rpy="1.5707963267948966 0 0"/>
    <parent link="arm_right_link_2_l"/>
    <child link="arm_right_link_3_e"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9671" upper="2.9671" effort="100" velocity="2.9671"/>
  </joint>

  <link name="arm_right_link_3_e">
    <collision>
      <!-- elbow housing -->
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.095"/></geometry>
    </collision>
  </link>

  <joint name="arm_right_joint_4_u" type="revolute">
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
    <parent link="arm_right_link_3_e"/>
    <child link="arm_right_link_4_u"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-2.3562" upper="2.3562" effort="100" velocity="2.9671"/>
  </joint>

  <link name="arm_right_link_4_u">
    <collision>
      <!-- forearm along +y, segment y in [0.16, 0.24] (elbow and wrist housings cover the ends) -->
      <origin xyz="0 0.20 0" rpy="-1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.065" length="0.08"/></geometry>
    </collision>
  </link>

  <joint name="arm_right_joint_5_r" type="revolute">
    <origin xyz="0 0.360 0" rpy="1.5707963267948966 0 0"/>
    <parent link="arm_right_link_4_u"/>
    <child link="arm_right_link_5_r"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-3.1416" upper="3.1416" effort="100" velocity="3.4907"/>
  </joint>

  <link name="arm_right_link_5_r">
    <collision>
      <!-- wrist housing -->
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.08"/></geometry>
    </collision>
  </link>

  <joint name="arm_right_joint_6_b" type="revolute">
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
    <parent link="arm_right_link_5_r"/>
    <child link="arm_right_link_6_b"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-1.9199" upper="1.9199" effort="100" velocity="3.4907"/>
  </joint>

  <link name="arm_right_link_6_b">
    <collision>
      <!-- wrist-to-flange along +y, segment y in [0.09, 0.11] -->
      <origin xyz="0 0.10 0" rpy="-1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.05" length="0.02"/></geometry>
    </collision>
  </link>

  <joint name="arm_right_joint_7_t" type="revolute">
    <origin xyz="0 0.155 0" rpy="-1.5707963267948966 0 0"/>
    <parent link="arm_right_link_6_b"/>
    <child link="arm_right_link_7_t"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.1416" upper="3.1416" effort="100" velocity="6.9813"/>
  </joint>

  <link name="arm_right_link_7_t">
    <collision>
      <!-- flange disk -->
      <origin xyz="0 0 -0.0075" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.015"/></geometry>
    </collision>
  </link>

  <joint name="arm_right_joint_tool0" type="fixed">
    <origin xyz="0 0 0" rpy="0 0 3.141592653589793"/>
    <parent link="arm_right_link_7_t"/>
    <child link="arm_right_tool0"/>
  </joint>

  <link name="arm_right_tool0"/>

  <joint name="gripper_mount" type="fixed">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="arm_right_tool0"/>
    <child link="gripper_base"/>
  </joint>

  <link name="gripper_base">
    <collision>
      <!-- coupling and body -->
      <origin xyz="0 0 0.035" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.07"/></geometry>
    </collision>
    <collision>
      <!-- palm (finger mechanism housing): Robotiq 2F-85 cross-section -->
      <origin xyz="0 0 0.08" rpy="0 0 0"/>
      <geometry><box size="0.075 0.085 0.03"/></geometry>
    </collision>
  </link>

  <joint name="gripper_left_finger_joint" type="fixed">
    <origin xyz="0 0.0535 0.1225" rpy="0 0 0"/>
    <parent link="gripper_base"/>
    <child link="gripper_left_finger"/>
  </joint>

  <link name="gripper_left_finger">
    <collision>
      <!-- finger pad and linkage: z in [-0.0575, 0.0275] from the joint -->
      <origin xyz="0 0 -0.015" rpy="0 0 0"/>
      <geometry><box size="0.03 0.022 0.085"/></geometry>
    </collision>
  </link>

  <joint name="gripper_right_finger_joint" type="fixed">
    <origin xyz="0 -0.0535 0.1225" rpy="0 0 0"/>
    <parent link="gripper_base"/>
    <child link="gripper_right_finger"/>
  </joint>

  <link name="gripper_right_finger">
    <collision>
      <!-- finger pad and linkage: z in [-0.0575, 0.0275] from the joint -->
      <origin xyz="0 0 -0.015" rpy="0 0 0"/>
      <geometry><box size="0.03 0.022 0.085"/></geometry>
    </collision>
  </link>
</robot>
