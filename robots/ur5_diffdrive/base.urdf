<?xml version="1.0"?>
<!-- A generic differential-drive base for the UR5 of example-robot-data (attached by wbmpc
     at the frame "arm_mount"). Units: metres, kilograms. Masses and inertias are plausible
     estimates (uniform boxes and cylinders). Four castors (spheres of 0.05 m and 3 kg on vertical
     prismatic joints, +-0.03 m) touch the ground level with the wheels at 0: the physics plants
     spring them (as on the MabiMobile); the MPC's model locks them. -->
<robot name="ur5_diffdrive_base">
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.15" rpy="0 0 0"/>
      <mass value="60"/>
      <inertia ixx="1.7" ixy="0" ixz="0" iyy="2.3" iyz="0" izz="3.2"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.17" rpy="0 0 0"/>
      <geometry><box size="0.7 0.55 0.24"/></geometry>
    </collision>
  </link>
  <link name="LEFT_WHEEL">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="2"/>
      <inertia ixx="0.0085" ixy="0" ixz="0" iyy="0.0085" iyz="0" izz="0.016"/>
    </inertial>
    <collision>
      <geometry><cylinder radius="0.125" length="0.05"/></geometry>
    </collision>
  </link>
  <joint name="LEFT_WHEEL_JOINT" type="continuous">
    <parent link="base_link"/>
    <child link="LEFT_WHEEL"/>
    <origin xyz="0 0.25 0.075" rpy="-1.570796327 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="80" velocity="10"/>
  </joint>
  <link name="RIGHT_WHEEL">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="2"/>
      <inertia ixx="0.0085" ixy="0" ixz="0" iyy="0.0085" iyz="0" izz="0.016"/>
    </inertial>
    <collision>
      <geometry><cylinder radius="0.125" length="0.05"/></geometry>
    </collision>
  </link>
  <joint name="RIGHT_WHEEL_JOINT" type="continuous">
    <parent link="base_link"/>
    <child link="RIGHT_WHEEL"/>
    <origin xyz="0 -0.25 0.075" rpy="-1.570796327 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="80" velocity="10"/>
  </joint>
  <link name="CASTOR_FL">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="3.0"/>
      <inertia ixx="0.003" ixy="0" ixz="0" iyy="0.003" iyz="0" izz="0.003"/>
    </inertial>
    <collision>
      <geometry><sphere radius="0.05"/></geometry>
    </collision>
  </link>
  <joint name="CASTOR_FL_SUSPENSION" type="prismatic">
    <parent link="base_link"/>
    <child link="CASTOR_FL"/>
    <origin xyz="0.27 0.18 0.0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.03" upper="0.03" effort="2000" velocity="1"/>
  </joint>
  <link name="CASTOR_FR">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="3.0"/>
      <inertia ixx="0.003" ixy="0" ixz="0" iyy="0.003" iyz="0" izz="0.003"/>
    </inertial>
    <collision>
      <geometry><sphere radius="0.05"/></geometry>
    </collision>
  </link>
  <joint name="CASTOR_FR_SUSPENSION" type="prismatic">
    <parent link="base_link"/>
    <child link="CASTOR_FR"/>
    <origin xyz="0.27 -0.18 0.0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.03" upper="0.03" effort="2000" velocity="1"/>
  </joint>
  <link name="CASTOR_RL">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="3.0"/>
      <inertia ixx="0.003" ixy="0" ixz="0" iyy="0.003" iyz="0" izz="0.003"/>
    </inertial>
    <collision>
      <geometry><sphere radius="0.05"/></geometry>
    </collision>
  </link>
  <joint name="CASTOR_RL_SUSPENSION" type="prismatic">
    <parent link="base_link"/>
    <child link="CASTOR_RL"/>
    <origin xyz="-0.27 0.18 0.0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.03" upper="0.03" effort="2000" velocity="1"/>
  </joint>
  <link name="CASTOR_RR">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="3.0"/>
      <inertia ixx="0.003" ixy="0" ixz="0" iyy="0.003" iyz="0" izz="0.003"/>
    </inertial>
    <collision>
      <geometry><sphere radius="0.05"/></geometry>
    </collision>
  </link>
  <joint name="CASTOR_RR_SUSPENSION" type="prismatic">
    <parent link="base_link"/>
    <child link="CASTOR_RR"/>
    <origin xyz="-0.27 -0.18 0.0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.03" upper="0.03" effort="2000" velocity="1"/>
  </joint>
  <link name="arm_mount"/>
  <joint name="ARM_MOUNT" type="fixed">
    <parent link="base_link"/>
    <child link="arm_mount"/>
    <origin xyz="0.15 0 0.29" rpy="0 0 0"/>
  </joint>
</robot>
