<?xml version="1.0"?>
<robot name="sloshless_jackal_j2n6s300">
  <link name="base_link" />
  <link name="chassis_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0" />
      <mass value="16.5" />
      <inertia ixx="0.340175" ixy="0" ixz="0" iyy="0.4407755" iyz="0" izz="0.6090755" />
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0" />
      <geometry>
        <box size="0.508 0.43 0.25" />
      </geometry>
      <material name="chassis_link_material">
        <color rgba="0.15 0.15 0.15 1" />
      </material>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0" />
      <geometry>
        <box size="0.508 0.43 0.25" />
      </geometry>
    </collision>
  </link>
  <joint name="chassis_joint" type="fixed">
    <origin xyz="0 0 0.165" rpy="0 0 0" />
    <parent link="base_link" />
    <child link="chassis_link" />
  </joint>
  <link name="front_left_wheel_link">
    <inertial>
      <origin xyz="0 0 0" rpy="1.570796327 0 0" />
      <mass value="0.125" />
      <inertia ixx="0.0003167916667" ixy="0" ixz="0" iyy="0.0003167916667" iyz="0" izz="0.00060025" />
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.570796327 0 0" />
      <geometry>
        <cylinder radius="0.098" length="0.04" />
      </geometry>
      <material name="front_left_wheel_link_material">
        <color rgba="0.05 0.05 0.05 1" />
      </material>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.570796327 0 0" />
      <geometry>
        <cylinder radius="0.098" length="0.04" />
      </geometry>
    </collision>
  </link>
  <joint name="front_left_wheel_joint" type="continuous">
    <origin xyz="0.131 0.188 -0.067" rpy="0 0 0" />
    <parent link="chassis_link" />
    <child link="front_left_wheel_link" />
    <axis xyz="0 1 0" />
    <limit effort="20" velocity="20.40816327" />
  </joint>
  <link name="front_right_wheel_link">
    <inertial>
      <origin xyz="0 0 0" rpy="1.570796327 0 0" />
      <mass value="0.125" />
      <inertia ixx="0.0003167916667" ixy="0" ixz="0" iyy="0.0003167916667" iyz="0" izz="0.00060025" />
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.570796327 0 0" />
      <geometry>
        <cylinder radius="0.098" length="0.04" />
      </geometry>
      <material name="front_right_wheel_link_material">
        <color rgba="0.05 0.05 0.05 1" />
      </material>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.570796327 0 0" />
      <geometry>
        <cylinder radius="0.098" length="0.04" />
      </geometry>
    </collision>
  </link>
  <joint name="front_right_wheel_joint" type="continuous">
    <origin xyz="0.131 -0.188 -0.067" rpy="0 0 0" />
    <parent link="chassis_link" />
    <child link="front_right_wheel_link" />
    <axis xyz="0 1 0" />
    <limit effort="20" velocity="20.40816327" />
  </joint>
  <link name="rear_left_wheel_link">
    <inertial>
      <origin xyz="0 0 0" rpy="1.570796327 0 0" />
      <mass value="0.125" />
      <inertia ixx="0.0003167916667" ixy="0" ixz="0" iyy="0.0003167916667" iyz="0" izz="0.00060025" />
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.570796327 0 0" />
      <geometry>
        <cylinder radius="0.098" length="0.04" />
      </geometry>
      <material name="rear_left_wheel_link_material">
        <color rgba="0.05 0.05 0.05 1" />
      </material>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.570796327 0 0" />
      <geometry>
        <cylinder radius="0.098" length="0.04" />
      </geometry>
    </collision>
  </link>
  <joint name="rear_left_wheel_joint" type="continuous">
    <origin xyz="-0.131 0.188 -0.067" rpy="0 0 0" />
    <parent link="chassis_link" />
    <child link="rear_left_wheel_link" />
    <axis xyz="0 1 0" />
    <limit effort="20" velocity="20.40816327" />
  </joint>
  <link name="rear_right_wheel_link">
    <inertial>
      <origin xyz="0 0 0" rpy="1.570796327 0 0" />
      <mass value="0.125" />
      <inertia ixx="0.0003167916667" ixy="0" ixz="0" iyy="0.0003167916667" iyz="0" izz="0.00060025" />
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.570796327 0 0" />
      <geometry>
        <cylinder radius="0.098" length="0.04" />
      </geometry>
      <material name="rear_right_wheel_link_material">
        <color rgba="0.05 0.05 0.05 1" />
      </material>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.570796327 0 0" />
      <geometry>
        <cylinder radius="0.098" length="0.04" />
      </geometry>
    </collision>
  </link>
  <joint name="rear_right_wheel_joint" type="continuous">
    <origin xyz="-0.131 -0.188 -0.067" rpy="0 0 0" />
    <parent link="chassis_link" />
    <child link="rear_right_wheel_link" />
    <axis xyz="0 1 0" />
    <limit effort="20" velocity="20.40816327" />
  </joint>
  <joint name="arm_mount_joint" type="fixed">
    <origin xyz="0.1 0 0.29" rpy="0 0 0.453057" />
    <parent link="base_link" />
    <child link="j2n6s300_link_base" />
  </joint>
  <link name="j2n6s300_link_base">
    <inertial>
      <origin xyz="0 0 0.078375" rpy="0 0 0" />
      <mass value="0.46784" />
      <inertia ixx="0.00119476833" ixy="0" ixz="0" iyy="0.00119476833" iyz="0" izz="0.000473688" />
    </inertial>
    <visual>
      <origin xyz="0 0 0.078375" rpy="0 0 0" />
      <geometry>
        <cylinder radius="0.045" length="0.15675" />
      </geometry>
      <material name="j2n6s300_link_base_material">
        <color rgba="0.85 0.85 0.88 1" />
      </material>
    </visual>
    <collision>
      <origin xyz="0 0 0.078375" rpy="0 0 0" />
      <geometry>
        <cylinder radius="0.045" length="0.15675" />
      </geometry>
    </collision>
  </link>
  <link name="j2n6s300_link_1">
    <inertial>
      <origin xyz="0 0.0008 -0.059375" rpy="0 3.128119785 1.570796327" />
      <mass value="0.7477" />
      <inertia ixx="0.001257327491" ixy="0" ixz="0" iyy="0.001257327491" iyz="0" izz="0.00075704625" />
    </inertial>
    <visual>
      <origin xyz="0 0.0008 -0.059375" rpy="0 3.128119785 1.570796327" />
      <geometry>
        <cylinder radius="0.045" length="0.1187607785" />
      </geometry>
      <material name="j2n6s300_link_1_material">
        <color rgba="0.25 0.25 0.3 1" />
      </material>
    </visual>
    <collision>
      <origin xyz="0 0.0008 -0.059375" rpy="0 3.128119785 1.570796327" />
      <geometry>
        <cylinder radius="0.045" length="0.1187607785" />
      </geometry>
    </collision>
  </link>
  <link name="j2n6s300_link_2">
    <inertial>
      <origin xyz="0 -0.205 0" rpy="0 1.570796327 -1.570796327" />
      <mass value="0.99" />
      <inertia ixx="0.01426425" ixy="0" ixz="0" iyy="0.01426425" iyz="0" izz="0.000792" />
    </inertial>
    <visual>
      <origin xyz="0 -0.205 0" rpy="0 1.570796327 -1.570796327" />
      <geometry>
        <cylinder radius="0.04" length="0.41" />
      </geometry>
      <material name="j2n6s300_link_2_material">
        <color rgba="0.85 0.85 0.88 1" />
      </material>
    </visual>
    <collision>
      <origin xyz="0 -0.205 0" rpy="0 1.570796327 -1.570796327" />
      <geometry>
        <cylinder radius="0.04" length="0.41" />
      </geometry>
    </collision>
  </link>
  <link name="j2n6s300_link_3">
    <inertial>
      <origin xyz="0 0.10365 -0.0057" rpy="0 1.625733755 1.570796327" />
      <mass value="0.6763" />
      <inertia ixx="0.002636344206" ixy="0" ixz="0" iyy="0.002636344206" iyz="0" izz="0.00041423375" />
    </inertial>
    <visual>
      <origin xyz="0 0.10365 -0.0057" rpy="0 1.625733755 1.570796327" />
      <geometry>
        <cylinder radius="0.035" length="0.2076132221" />
      </geometry>
      <material name="j2n6s300_link_3_material">
        <color rgba="0.25 0.25 0.3 1" />
      </material>
    </visual>
    <collision>
      <origin xyz="0 0.10365 -0.0057" rpy="0 1.625733755 1.570796327" />
      <geometry>
        <cylinder radius="0.035" length="0.2076132221" />
      </geometry>
    </collision>
  </link>
  <link name="j2n6s300_link_4">
    <inertial>
      <origin xyz="0 -0.018515 -0.03207" rpy="0 2.618008451 -1.570796327" />
      <mass value="0.426367" />
      <inertia ixx="0.0002908235272" ixy="0" ixz="0" iyy="0.0002908235272" iyz="0" izz="0.00019186515" />
    </inertial>
    <visual>
      <origin xyz="0 -0.018515 -0.03207" rpy="0 2.618008451 -1.570796327" />
      <geometry>
        <cylinder radius="0.03" length="0.07406186941" />
      </geometry>
      <material name="j2n6s300_link_4_material">
        <color rgba="0.85 0.85 0.88 1" />
      </material>
    </visual>
    <collision>
      <origin xyz="0 -0.018515 -0.03207" rpy="0 2.618008451 -1.570796327" />
      <geometry>
        <cylinder radius="0.03" length="0.07406186941" />
      </geometry>
    </collision>
  </link>
  <link name="j2n6s300_link_5">
    <inertial>
      <origin xyz="0 -0.018515 -0.03207" rpy="0 2.618008451 -1.570796327" />
      <mass value="0.426367" />
      <inertia ixx="0.0002908235272" ixy="0" ixz="0" iyy="0.0002908235272" iyz="0" izz="0.00019186515" />
    </inertial>
    <visual>
      <origin xyz="0 -0.018515 -0.03207" rpy="0 2.618008451 -1.570796327" />
      <geometry>
        <cylinder radius="0.03" length="0.07406186941" />
      </geometry>
      <material name="j2n6s300_link_5_material">
        <color rgba="0.25 0.25 0.3 1" />
      </material>
    </visual>
    <collision>
      <origin xyz="0 -0.018515 -0.03207" rpy="0 2.618008451 -1.570796327" />
      <geometry>
        <cylinder radius="0.03" length="0.07406186941" />
      </geometry>
    </collision>
  </link>
  <link name="j2n6s300_link_6">
    <inertial>
      <origin xyz="0 0 -0.08" rpy="0 3.141592654 0" />
      <mass value="0.99" />
      <inertia ixx="0.0024151875" ixy="0" ixz="0" iyy="0.0024151875" iyz="0" izz="0.000606375" />
    </inertial>
    <visual>
      <origin xyz="0 0 -0.08" rpy="0 3.141592654 0" />
      <geometry>
        <cylinder radius="0.035" length="0.16" />
      </geometry>
      <material name="j2n6s300_link_6_material">
        <color rgba="0.85 0.85 0.88 1" />
      </material>
    </visual>
    <collision>
      <origin xyz="0 0 -0.08" rpy="0 3.141592654 0" />
      <geometry>
        <cylinder radius="0.035" length="0.16" />
      </geometry>
    </collision>
  </link>
  <joint name="j2n6s300_joint_1" type="continuous">
    <origin xyz="0 0 0.15675" rpy="0 3.141592654 0" />
    <parent link="j2n6s300_link_base" />
    <child link="j2n6s300_link_1" />
    <axis xyz="0 0 1" />
    <limit effort="40" velocity="0.6283185307179586" />
  </joint>
  <joint name="j2n6s300_joint_2" type="revolute">
    <origin xyz="0 0.0016 -0.11875" rpy="-1.570796327 0 3.141592654" />
    <parent link="j2n6s300_link_1" />
    <child link="j2n6s300_link_2" />
    <axis xyz="0 0 1" />
    <limit lower="0.8203047484373349" upper="5.462880558742252" effort="80" velocity="0.6283185307179586" />
  </joint>
  <joint name="j2n6s300_joint_3" type="revolute">
    <origin xyz="0 -0.41 0" rpy="0 3.141592654 0" />
    <parent link="j2n6s300_link_2" />
    <child link="j2n6s300_link_3" />
    <axis xyz="0 0 1" />
    <limit lower="0.33161255787892263" upper="5.951572749300664" effort="40" velocity="0.6283185307179586" />
  </joint>
  <joint name="j2n6s300_joint_4" type="continuous">
    <origin xyz="0 0.2073 -0.0114" rpy="-1.570796327 0 3.141592654" />
    <parent link="j2n6s300_link_3" />
    <child link="j2n6s300_link_4" />
    <axis xyz="0 0 1" />
    <limit effort="20" velocity="0.8377580409572782" />
  </joint>
  <joint name="j2n6s300_joint_5" type="continuous">
    <origin xyz="0 -0.03703 -0.06414" rpy="1.047197551 0 3.141592654" />
    <parent link="j2n6s300_link_4" />
    <child link="j2n6s300_link_5" />
    <axis xyz="0 0 1" />
    <limit effort="20" velocity="0.8377580409572782" />
  </joint>
  <joint name="j2n6s300_joint_6" type="continuous">
    <origin xyz="0 -0.03703 -0.06414" rpy="1.047197551 0 3.141592654" />
    <parent link="j2n6s300_link_5" />
    <child link="j2n6s300_link_6" />
    <axis xyz="0 0 1" />
    <limit effort="20" velocity="0.8377580409572782" />
  </joint>
  <link name="j2n6s300_end_effector" />
  <joint name="j2n6s300_joint_end_effector" type="fixed">
    <origin xyz="0 0 -0.16" rpy="3.141592654 0 1.570796327" />
    <parent link="j2n6s300_link_6" />
    <child link="j2n6s300_end_effector" />
  </joint>
  <link name="tray">
    <inertial>
      <origin xyz="0 0 -0.004" rpy="0 0 0" />
      <mass value="0.25" />
      <inertia ixx="0.001009666667" ixy="0" ixz="0" iyy="0.001634666667" iyz="0" izz="0.002641666667" />
    </inertial>
    <visual>
      <origin xyz="0 0 -0.004" rpy="0 0 0" />
      <geometry>
        <box size="0.28 0.22 0.008" />
      </geometry>
      <material name="tray_material">
        <color rgba="0.75 0.55 0.3 1" />
      </material>
    </visual>
    <collision>
      <origin xyz="0 0 -0.004" rpy="0 0 0" />
      <geometry>
        <box size="0.28 0.22 0.008" />
      </geometry>
    </collision>
  </link>
  <joint name="tray_joint" type="fixed">
    <origin xyz="0.000771 0.003922 0.149856" rpy="3.141593 -1.534893 1.376635" />
    <parent link="j2n6s300_end_effector" />
    <child link="tray" />
  </joint>
</robot>
