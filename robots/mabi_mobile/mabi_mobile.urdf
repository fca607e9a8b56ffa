<?xml version="1.0"?>
<!-- MabiMobile: differential-drive base with four castors carrying a Mabi Speedy 12 arm.
     Written for wbmpc from the public kinematic facts (link frames, limits, collision
     cylinders); masses of the arm links are the published ones, base, wheel and castor
     masses and every inertia are plausible estimates (uniform cylinders and boxes).
     The four castors sit on vertical prismatic joints (CASTOR_*_SUSPENSION, +-0.03 m): the
     physics plant puts a spring-damper on them (the real robot's castor suspension, which
     lets the base pitch as the arm moves the centre of mass); the MPC's model locks them at 0,
     where the castor spheres touch the ground level with the driven wheels.
     Units: metres, kilograms, radians. -->
<robot name="mabi_mobile">
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.16" rpy="0 0 0"/>
      <mass value="90.0"/>
      <inertia ixx="4.038" ixy="0" ixz="0" iyy="5.163" iyz="0" izz="8.475"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.175" rpy="0 0 0"/>
      <geometry><box size="0.8 0.7 0.25"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.175" rpy="0 0 0"/>
      <geometry><box size="0.8 0.7 0.25"/></geometry>
    </collision>
  </link>
  <link name="LEFT_WHEEL">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="3.0"/>
      <inertia ixx="0.017775" ixy="0" ixz="0" iyy="0.017775" iyz="0" izz="0.03375"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.15" length="0.06"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.15" length="0.06"/></geometry>
    </collision>
  </link>
  <joint name="LEFT_WHEEL_JOINT" type="continuous">
    <parent link="base_link"/>
    <child link="LEFT_WHEEL"/>
    <origin xyz="0 0.29 0.1" rpy="-1.570796327 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="80" velocity="10"/>
  </joint>
  <link name="RIGHT_WHEEL">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="3.0"/>
      <inertia ixx="0.017775" ixy="0" ixz="0" iyy="0.017775" iyz="0" izz="0.03375"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.15" length="0.06"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.15" length="0.06"/></geometry>
    </collision>
  </link>
  <joint name="RIGHT_WHEEL_JOINT" type="continuous">
    <parent link="base_link"/>
    <child link="RIGHT_WHEEL"/>
    <origin xyz="0 -0.29 0.1" rpy="-1.570796327 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="80" velocity="10"/>
  </joint>
  <link name="CASTOR_FL">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="2.5"/>
      <inertia ixx="0.0025" ixy="0" ixz="0" iyy="0.0025" iyz="0" izz="0.0025"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.05"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.05"/></geometry>
    </collision>
  </link>
  <joint name="CASTOR_FL_SUSPENSION" type="prismatic">
    <parent link="base_link"/>
    <child link="CASTOR_FL"/>
    <origin xyz="0.25 0.185 0.0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.03" upper="0.03" effort="2000" velocity="1"/>
  </joint>
  <link name="CASTOR_FR">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="2.5"/>
      <inertia ixx="0.0025" ixy="0" ixz="0" iyy="0.0025" iyz="0" izz="0.0025"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.05"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.05"/></geometry>
    </collision>
  </link>
  <joint name="CASTOR_FR_SUSPENSION" type="prismatic">
    <parent link="base_link"/>
    <child link="CASTOR_FR"/>
    <origin xyz="0.25 -0.185 0.0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.03" upper="0.03" effort="2000" velocity="1"/>
  </joint>
  <link name="CASTOR_RL">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="2.5"/>
      <inertia ixx="0.0025" ixy="0" ixz="0" iyy="0.0025" iyz="0" izz="0.0025"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.05"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.05"/></geometry>
    </collision>
  </link>
  <joint name="CASTOR_RL_SUSPENSION" type="prismatic">
    <parent link="base_link"/>
    <child link="CASTOR_RL"/>
    <origin xyz="-0.25 0.185 0.0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.03" upper="0.03" effort="2000" velocity="1"/>
  </joint>
  <link name="CASTOR_RR">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="2.5"/>
      <inertia ixx="0.0025" ixy="0" ixz="0" iyy="0.0025" iyz="0" izz="0.0025"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.05"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.05"/></geometry>
    </collision>
  </link>
  <joint name="CASTOR_RR_SUSPENSION" type="prismatic">
    <parent link="base_link"/>
    <child link="CASTOR_RR"/>
    <origin xyz="-0.25 -0.185 0.0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.03" upper="0.03" effort="2000" velocity="1"/>
  </joint>
  <link name="arm_base">
    <inertial>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.00666667" ixy="0" ixz="0" iyy="0.00666667" iyz="0" izz="0.01"/>
    </inertial>
  </link>
  <joint name="ARM_MOUNT" type="fixed">
    <parent link="base_link"/>
    <child link="arm_base"/>
    <origin xyz="0 0 0.4" rpy="0 0 1.570796327"/>
  </joint>
  <link name="SHOULDER">
    <inertial>
      <origin xyz="0 0 -0.03" rpy="0 0 0"/>
      <mass value="7.6495"/>
      <inertia ixx="0.07675" ixy="0" ixz="0" iyy="0.07675" iyz="0" izz="0.0309805"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.03" rpy="0 0 0"/>
      <geometry><cylinder radius="0.09" length="0.31"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 -0.03" rpy="0 0 0"/>
      <geometry><cylinder radius="0.09" length="0.31"/></geometry>
    </collision>
  </link>
  <joint name="SH_ROT" type="revolute">
    <parent link="arm_base"/>
    <child link="SHOULDER"/>
    <origin xyz="0 0 0.189" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-5.23599" upper="5.23599" velocity="1.309" effort="150"/>
  </joint>
  <link name="ARM">
    <inertial>
      <origin xyz="0.36 0 0.195" rpy="0 0 0"/>
      <mass value="13.6405"/>
      <inertia ixx="0.332004" ixy="0" ixz="0" iyy="0.332004" iyz="0" izz="0.0492763"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.205" rpy="0 0 0"/>
      <geometry><cylinder radius="0.09" length="0.22"/></geometry>
    </visual>
    <visual>
      <origin xyz="0.36 0 0.195" rpy="0 1.570796327 0"/>
      <geometry><cylinder radius="0.085" length="0.52"/></geometry>
    </visual>
    <visual>
      <origin xyz="0.7 0 0.205" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.19"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0.205" rpy="0 0 0"/>
      <geometry><cylinder radius="0.09" length="0.22"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.36 0 0.195" rpy="0 1.570796327 0"/>
      <geometry><cylinder radius="0.085" length="0.52"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.7 0 0.205" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.19"/></geometry>
    </collision>
  </link>
  <joint name="SH_FLE" type="revolute">
    <parent link="SHOULDER"/>
    <child link="ARM"/>
    <origin xyz="0 0 0" rpy="-1.570796327 0 1.570796327"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159" upper="0" velocity="1.309" effort="150"/>
  </joint>
  <link name="ELBOW">
    <inertial>
      <origin xyz="0.115 0 0" rpy="0 0 0"/>
      <mass value="4.648"/>
      <inertia ixx="0.0870214" ixy="0" ixz="0" iyy="0.0870214" iyz="0" izz="0.0101233"/>
    </inertial>
    <visual>
      <origin xyz="0.115 0 0" rpy="0 1.570796327 0"/>
      <geometry><cylinder radius="0.066" length="0.46"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.115 0 0" rpy="0 1.570796327 0"/>
      <geometry><cylinder radius="0.066" length="0.46"/></geometry>
    </collision>
  </link>
  <joint name="EL_FLE" type="revolute">
    <parent link="ARM"/>
    <child link="ELBOW"/>
    <origin xyz="0.7 0 0.04" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.47837" upper="2.47837" velocity="2.53073" effort="100"/>
  </joint>
  <link name="FOREARM">
    <inertial>
      <origin xyz="0 0.115 0.37" rpy="0 0 0"/>
      <mass value="5.7272"/>
      <inertia ixx="0.033128" ixy="0" ixz="0" iyy="0.033128" iyz="0" izz="0.00659773"/>
    </inertial>
    <visual>
      <origin xyz="0 0.115 0.37" rpy="0 0 0"/>
      <geometry><cylinder radius="0.048" length="0.25"/></geometry>
    </visual>
    <visual>
      <origin xyz="0 0.13 0.55" rpy="1.570796327 0 0"/>
      <geometry><cylinder radius="0.05" length="0.145"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0.115 0.37" rpy="0 0 0"/>
      <geometry><cylinder radius="0.048" length="0.25"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0.13 0.55" rpy="1.570796327 0 0"/>
      <geometry><cylinder radius="0.05" length="0.145"/></geometry>
    </collision>
  </link>
  <joint name="EL_ROT" type="revolute">
    <parent link="ELBOW"/>
    <child link="FOREARM"/>
    <origin xyz="0 0 0" rpy="1.570796327 0 1.570796327"/>
    <axis xyz="0 0 1"/>
    <limit lower="-5.23599" upper="5.23599" velocity="2.53073" effort="40"/>
  </joint>
  <link name="WRIST_1">
    <inertial>
      <origin xyz="0 0.016 0" rpy="0 0 0"/>
      <mass value="1.971"/>
      <inertia ixx="0.00482961" ixy="0" ixz="0" iyy="0.00482961" iyz="0" izz="0.00246375"/>
    </inertial>
    <visual>
      <origin xyz="0 0.016 0" rpy="1.570796327 0 0"/>
      <geometry><cylinder radius="0.05" length="0.148"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0.016 0" rpy="1.570796327 0 0"/>
      <geometry><cylinder radius="0.05" length="0.148"/></geometry>
    </collision>
  </link>
  <joint name="WR_FLE" type="revolute">
    <parent link="FOREARM"/>
    <child link="WRIST_1"/>
    <origin xyz="0 0 0.55" rpy="-1.570796327 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.3911" upper="2.3911" velocity="4.79966" effort="40"/>
  </joint>
  <link name="WRIST_2">
    <inertial>
      <origin xyz="0 0 -0.02" rpy="0 0 0"/>
      <mass value="1.7058"/>
      <inertia ixx="0.00127139" ixy="0" ixz="0" iyy="0.00127139" iyz="0" izz="0.00213225"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.02" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.038"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 -0.02" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.038"/></geometry>
    </collision>
  </link>
  <joint name="WR_ROT" type="revolute">
    <parent link="WRIST_1"/>
    <child link="WRIST_2"/>
    <origin xyz="0 -0.1 0" rpy="1.570796327 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159" upper="3.14159" velocity="4.79966" effort="40"/>
  </joint>
  <link name="ENDEFFECTOR">
    <inertial>
      <origin xyz="0 0 -0.09" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.00084" ixy="0" ixz="0" iyy="0.00084" iyz="0" izz="6e-05"/>
    </inertial>
  </link>
  <joint name="TOOL_MOUNT" type="fixed">
    <parent link="WRIST_2"/>
    <child link="ENDEFFECTOR"/>
    <origin xyz="0 0 0.1819" rpy="0 0 1.570796327"/>
  </joint>
</robot>
