<?xml version="1.0"?>
<!-- A whole-body test model for rectipose.io.urdf: branching, fixed joints, rotated joint frames,
     continuous and prismatic joints, a joint without <axis> (1 0 0), limits. MuJoCo compiles it
     (the <mujoco> element keeps the fixed links as bodies) as the reference. -->
<robot name="test_humanoid_urdf">
  <mujoco><compiler fusestatic="false" discardvisual="true"/></mujoco>
  <link name="pelvis">
    <inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <visual><geometry><box size="0.05 0.05 0.05"/></geometry></visual>
  </link>
  <link name="torso">
    <inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <visual><geometry><box size="0.05 0.05 0.05"/></geometry></visual>
  </link>
  <link name="chest">
    <inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <visual><geometry><box size="0.05 0.05 0.05"/></geometry></visual>
  </link>
  <link name="head">
    <inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <visual><geometry><box size="0.05 0.05 0.05"/></geometry></visual>
  </link>
  <link name="upper_arm_r">
    <inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <visual><geometry><box size="0.05 0.05 0.05"/></geometry></visual>
  </link>
  <link name="lower_arm_r">
    <inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <visual><geometry><box size="0.05 0.05 0.05"/></geometry></visual>
  </link>
  <link name="hand_r">
    <inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <visual><geometry><box size="0.05 0.05 0.05"/></geometry></visual>
  </link>
  <link name="upper_arm_l">
    <inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <visual><geometry><box size="0.05 0.05 0.05"/></geometry></visual>
  </link>
  <link name="lower_arm_l">
    <inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <visual><geometry><box size="0.05 0.05 0.05"/></geometry></visual>
  </link>
  <link name="hand_l">
    <inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <visual><geometry><box size="0.05 0.05 0.05"/></geometry></visual>
  </link>
  <link name="thigh_r">
    <inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <visual><geometry><box size="0.05 0.05 0.05"/></geometry></visual>
  </link>
  <link name="shin_r">
    <inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <visual><geometry><box size="0.05 0.05 0.05"/></geometry></visual>
  </link>
  <link name="foot_r">
    <inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <visual><geometry><box size="0.05 0.05 0.05"/></geometry></visual>
  </link>
  <link name="thigh_l">
    <inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <visual><geometry><box size="0.05 0.05 0.05"/></geometry></visual>
  </link>
  <link name="shin_l">
    <inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <visual><geometry><box size="0.05 0.05 0.05"/></geometry></visual>
  </link>
  <link name="foot_l">
    <inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <visual><geometry><box size="0.05 0.05 0.05"/></geometry></visual>
  </link>
  <link name="toe_l">
    <inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <visual><geometry><box size="0.05 0.05 0.05"/></geometry></visual>
  </link>
  <link name="camera">
    <inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <visual><geometry><box size="0.05 0.05 0.05"/></geometry></visual>
  </link>
  <joint name="waist_yaw" type="revolute">
    <parent link="pelvis"/>
    <child link="torso"/>
    <origin xyz="0 0 0.2" rpy="0 0 0.1"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.8" upper="0.8" effort="100" velocity="10"/>
  </joint>
  <joint name="waist_pitch_fixed" type="fixed">
    <parent link="torso"/>
    <child link="chest"/>
    <origin xyz="0.01 0 0.25" rpy="0.05 0.1 0"/>
  </joint>
  <joint name="neck" type="continuous">
    <parent link="chest"/>
    <child link="head"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/>
    <axis xyz="0 0.6 0.8"/>
  </joint>
  <joint name="camera_mount" type="fixed">
    <parent link="head"/>
    <child link="camera"/>
    <origin xyz="0.1 0 0.05" rpy="0 0.3 0"/>
  </joint>
  <joint name="shoulder_r" type="revolute">
    <parent link="chest"/>
    <child link="upper_arm_r"/>
    <origin xyz="0 -0.2 0" rpy="0.5 0 0.2"/>
    <axis xyz="2 1 1"/>
    <limit lower="-1.5" upper="1.5" effort="100" velocity="10"/>
  </joint>
  <joint name="elbow_r" type="revolute">
    <parent link="upper_arm_r"/>
    <child link="lower_arm_r"/>
    <origin xyz="0.18 -0.18 -0.18" rpy="0 0.2 0"/>
    <axis xyz="0 -1 1"/>
    <limit lower="-1.6" upper="0.8" effort="100" velocity="10"/>
  </joint>
  <joint name="wrist_r" type="fixed">
    <parent link="lower_arm_r"/>
    <child link="hand_r"/>
    <origin xyz="0.18 0.18 0.18" rpy="0 0 1.5707963"/>
  </joint>
  <joint name="shoulder_l" type="revolute">
    <parent link="chest"/>
    <child link="upper_arm_l"/>
    <origin xyz="0 0.2 0" rpy="-0.5 0 -0.2"/>
    <limit lower="-1.5" upper="1.5" effort="100" velocity="10"/>
  </joint>
  <joint name="elbow_l" type="revolute">
    <parent link="upper_arm_l"/>
    <child link="lower_arm_l"/>
    <origin xyz="0.18 0.18 -0.18" rpy="0 0.2 0"/>
    <axis xyz="0 1 1"/>
    <limit lower="-1.6" upper="0.8" effort="100" velocity="10"/>
  </joint>
  <joint name="wrist_l" type="prismatic">
    <parent link="lower_arm_l"/>
    <child link="hand_l"/>
    <origin xyz="0.18 -0.18 0.18" rpy="0 0 0"/>
    <axis xyz="1 1 0"/>
    <limit lower="-0.02" upper="0.02" effort="100" velocity="10"/>
  </joint>
  <joint name="hip_r" type="revolute">
    <parent link="pelvis"/>
    <child link="thigh_r"/>
    <origin xyz="0 -0.1 -0.04" rpy="0.2 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1.0" upper="1.7" effort="100" velocity="10"/>
  </joint>
  <joint name="knee_r" type="revolute">
    <parent link="thigh_r"/>
    <child link="shin_r"/>
    <origin xyz="0 0.01 -0.403" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.6" upper="0" effort="100" velocity="10"/>
  </joint>
  <joint name="ankle_r" type="revolute">
    <parent link="shin_r"/>
    <child link="foot_r"/>
    <origin xyz="0 0 -0.45" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.9" upper="0.9" effort="100" velocity="10"/>
  </joint>
  <joint name="hip_l" type="revolute">
    <parent link="pelvis"/>
    <child link="thigh_l"/>
    <origin xyz="0 0.1 -0.04" rpy="-0.2 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1.0" upper="1.7" effort="100" velocity="10"/>
  </joint>
  <joint name="knee_l" type="revolute">
    <parent link="thigh_l"/>
    <child link="shin_l"/>
    <origin xyz="0 -0.01 -0.403" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.6" upper="0" effort="100" velocity="10"/>
  </joint>
  <joint name="ankle_l" type="revolute">
    <parent link="shin_l"/>
    <child link="foot_l"/>
    <origin xyz="0 0 -0.45" rpy="0 0 0.1"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.9" upper="0.9" effort="100" velocity="10"/>
  </joint>
  <joint name="toe_l" type="revolute">
    <parent link="foot_l"/>
    <child link="toe_l"/>
    <origin xyz="0.12 0 -0.05" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.5" upper="0.5" effort="100" velocity="10"/>
  </joint>
</robot>
