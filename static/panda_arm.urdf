<?xml version="1.0"?>
<robot name="panda_arm">
  <material name="white"><color rgba="0.92 0.92 0.92 1"/></material>
  <material name="grey"><color rgba="0.45 0.47 0.5 1"/></material>
  <material name="dark"><color rgba="0.2 0.22 0.25 1"/></material>
  <link name="panda_link0">
    <inertial><origin xyz="0 0 0.1" rpy="0 0 0"/><mass value="0.63"/><inertia ixx="0.00287175" iyy="0.00287175" izz="0.0015435" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.1" rpy="0 0 0"/><geometry><cylinder radius="0.07" length="0.2"/></geometry><material name="white"/></visual>
    <collision><origin xyz="0 0 0.1" rpy="0 0 0"/><geometry><cylinder radius="0.07" length="0.2"/></geometry></collision>
  </link>
  <link name="panda_link1">
    <inertial><origin xyz="0 0 -0.1" rpy="0 0 0"/><mass value="4.97"/><inertia ixx="0.0210397" iyy="0.0210397" izz="0.008946" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 -0.1" rpy="0 0 0"/><geometry><cylinder radius="0.06" length="0.2"/></geometry><material name="grey"/></visual>
    <collision><origin xyz="0 0 -0.1" rpy="0 0 0"/><geometry><cylinder radius="0.06" length="0.2"/></geometry></collision>
  </link>
  <link name="panda_link2">
    <inertial><origin xyz="0 -0.15 0" rpy="1.5708 0 0"/><mass value="0.646"/><inertia ixx="0.0054264" iyy="0.0054264" izz="0.0011628" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 -0.15 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.06" length="0.3"/></geometry><material name="white"/></visual>
    <collision><origin xyz="0 -0.15 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.06" length="0.3"/></geometry></collision>
  </link>
  <link name="panda_link3">
    <inertial><origin xyz="0.04 0 0" rpy="0 0 0"/><mass value="3.228"/><inertia ixx="0.00631478" iyy="0.00631478" izz="0.00488235" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.04 0 0" rpy="0 0 0"/><geometry><cylinder radius="0.055" length="0.12"/></geometry><material name="grey"/></visual>
    <collision><origin xyz="0.04 0 0" rpy="0 0 0"/><geometry><cylinder radius="0.055" length="0.12"/></geometry></collision>
  </link>
  <link name="panda_link4">
    <inertial><origin xyz="-0.0825 0.18 0" rpy="1.5708 0 0"/><mass value="3.587"/><inertia ixx="0.0296152" iyy="0.0296152" izz="0.00542534" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="-0.0825 0.18 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.055" length="0.3"/></geometry><material name="white"/></visual>
    <collision><origin xyz="-0.0825 0.18 0" rpy="1.5708 0 0"/><geometry><cylinder radius="0.055" length="0.3"/></geometry></collision>
  </link>
  <link name="panda_link5">
    <inertial><origin xyz="0 0 -0.03" rpy="0 0 0"/><mass value="1.225"/><inertia ixx="0.00223563" iyy="0.00223563" izz="0.00153125" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 -0.03" rpy="0 0 0"/><geometry><cylinder radius="0.05" length="0.12"/></geometry><material name="grey"/></visual>
    <collision><origin xyz="0 0 -0.03" rpy="0 0 0"/><geometry><cylinder radius="0.05" length="0.12"/></geometry></collision>
  </link>
  <link name="panda_link6">
    <inertial><origin xyz="0.05 0 0" rpy="0 1.5708 0"/><mass value="1.666"/><inertia ixx="0.00284261" iyy="0.00284261" izz="0.00168682" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.05 0 0" rpy="0 1.5708 0"/><geometry><cylinder radius="0.045" length="0.12"/></geometry><material name="white"/></visual>
    <collision><origin xyz="0.05 0 0" rpy="0 1.5708 0"/><geometry><cylinder radius="0.045" length="0.12"/></geometry></collision>
  </link>
  <link name="panda_link7">
    <inertial><origin xyz="0 0 0.05" rpy="0 0 0"/><mass value="0.735"/><inertia ixx="0.0009065" iyy="0.0009065" izz="0.000588" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.05" rpy="0 0 0"/><geometry><cylinder radius="0.04" length="0.1"/></geometry><material name="grey"/></visual>
    <collision><origin xyz="0 0 0.05" rpy="0 0 0"/><geometry><cylinder radius="0.04" length="0.1"/></geometry></collision>
  </link>
  <joint name="panda_joint1" type="revolute">
    <parent link="panda_link0"/><child link="panda_link1"/>
    <origin xyz="0 0 0.333" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.175" effort="87"/>
  </joint>
  <joint name="panda_joint2" type="revolute">
    <parent link="panda_link1"/><child link="panda_link2"/>
    <origin xyz="0 0 0" rpy="-1.5708 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-1.7628" upper="1.7628" velocity="2.175" effort="87"/>
  </joint>
  <joint name="panda_joint3" type="revolute">
    <parent link="panda_link2"/><child link="panda_link3"/>
    <origin xyz="0 -0.316 0" rpy="1.5708 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.175" effort="87"/>
  </joint>
  <joint name="panda_joint4" type="revolute">
    <parent link="panda_link3"/><child link="panda_link4"/>
    <origin xyz="0.0825 0 0" rpy="1.5708 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.0718" upper="-0.0698" velocity="2.175" effort="87"/>
  </joint>
  <joint name="panda_joint5" type="revolute">
    <parent link="panda_link4"/><child link="panda_link5"/>
    <origin xyz="-0.0825 0.384 0" rpy="-1.5708 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.61" effort="12"/>
  </joint>
  <joint name="panda_joint6" type="revolute">
    <parent link="panda_link5"/><child link="panda_link6"/>
    <origin xyz="0 0 0" rpy="1.5708 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-0.0175" upper="3.7525" velocity="2.61" effort="12"/>
  </joint>
  <joint name="panda_joint7" type="revolute">
    <parent link="panda_link6"/><child link="panda_link7"/>
    <origin xyz="0.088 0 0" rpy="1.5708 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.8973" upper="2.8973" velocity="2.61" effort="12"/>
  </joint>
  <link name="panda_flange">
    <inertial><mass value="0.01"/><inertia ixx="1e-6" iyy="1e-6" izz="1e-6" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="panda_joint8" type="fixed">
    <parent link="panda_link7"/><child link="panda_flange"/>
    <origin xyz="0 0 0.107" rpy="0 0 0"/>
  </joint>
</robot>
