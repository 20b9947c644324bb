<?xml version="1.0"?>
<!--
  elbow3: a 3R anthropomorphic arm (gravsym bundled robot).
  Shoulder height 0.3 m (base plinth 0.1 m + column 0.2 m), upper arm 0.4 m, forearm 0.3 m.
  The same physical robot as elbow3_dh.toml (standard DH) and elbow3_mdh.toml (modified DH):
  same joint angles, same signs, same masses, centres of mass and inertias.
  URDF frames: joint 1 vertical (z) at the top of the plinth; joints 2 and 3 horizontal about
  (0,-1,0), so that a positive q2 / q3 raises the arm as in the DH tables; q = 0 is the arm
  stretched horizontally along +x. tool0 is the DH frame 3 (x along the forearm, z = -y).
  Inertias are about the centre of mass, axes parallel to the link frame. Units: m, kg, rad.
-->
<robot name="elbow3">
  <link name="base_link"/>

  <link name="link1">
    <inertial>
      <origin xyz="0.02 0.01 0.1" rpy="0 0 0"/>
      <mass value="3.0"/>
      <inertia ixx="0.02" ixy="0" ixz="0.001" iyy="0.021" iyz="0" izz="0.012"/>
    </inertial>
  </link>

  <link name="link2">
    <inertial>
      <origin xyz="0.2 0.02 0.015" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.004" ixy="0.0005" ixz="-0.0003" iyy="0.028" iyz="0.0002" izz="0.029"/>
    </inertial>
  </link>

  <link name="link3">
    <inertial>
      <origin xyz="0.15 -0.02 0.01" rpy="0 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.002" ixy="-0.0004" ixz="0.0002" iyy="0.012" iyz="-0.0001" izz="0.0125"/>
    </inertial>
  </link>

  <link name="tool0"/>

  <joint name="shoulder_yaw" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" effort="40" velocity="2"/>
  </joint>

  <joint name="shoulder_pitch" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.0" upper="2.0" effort="40" velocity="2"/>
  </joint>

  <joint name="elbow" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.4 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.6" upper="2.6" effort="20" velocity="2"/>
  </joint>

  <joint name="tool0_fixed" type="fixed">
    <parent link="link3"/>
    <child link="tool0"/>
    <origin xyz="0.3 0 0" rpy="1.5707963267948966 0 0"/>
  </joint>
</robot>
