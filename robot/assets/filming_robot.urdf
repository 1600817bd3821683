<?xml version="1.0"?>
<!--
  The Dolly Studio filming robot: a ROSbot-2.0-like skid-steer base (about
  0.20 x 0.15 m, four 85 mm wheels, about 5 kg) with a pan/tilt camera turret whose
  lens sits 0.25 m above the floor. The base origin is at wheel-axle height.
  Dimensions must match robot/config.py (RobotConfig); a test checks them.
  Tilt is about -y so that a positive tilt angle looks up.
-->
<robot name="dolly_filming_robot">
  <material name="body"><color rgba="0.15 0.15 0.17 1"/></material>
  <material name="tyre"><color rgba="0.05 0.05 0.05 1"/></material>
  <material name="turret"><color rgba="0.75 0.75 0.78 1"/></material>
  <material name="lens"><color rgba="0.1 0.3 0.9 1"/></material>

  <link name="base_link">
    <inertial>
      <!-- At the link origin, so that PyBullet's base position is the axle centre. -->
      <mass value="4.0"/>
      <inertia ixx="0.0097" ixy="0" ixz="0" iyy="0.0155" iyz="0" izz="0.0208"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.02"/>
      <geometry><box size="0.20 0.15 0.08"/></geometry>
      <material name="body"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.02"/>
      <geometry><box size="0.20 0.15 0.08"/></geometry>
    </collision>
  </link>

  <!-- Wheels: cylinders rotated so that their axis is y, colliding as spheres of the
       wheel radius: one contact point per tyre (its small contact patch), smooth under
       skid-steer scrub and half the solver work of a cylinder's four points. -->
  <link name="wheel_front_left">
    <inertial><mass value="0.1"/><inertia ixx="5e-5" ixy="0" ixz="0" iyy="9e-5" iyz="0" izz="5e-5"/></inertial>
    <visual><origin rpy="1.5708 0 0"/><geometry><cylinder radius="0.0425" length="0.035"/></geometry><material name="tyre"/></visual>
    <collision><geometry><sphere radius="0.0425"/></geometry></collision>
  </link>
  <link name="wheel_rear_left">
    <inertial><mass value="0.1"/><inertia ixx="5e-5" ixy="0" ixz="0" iyy="9e-5" iyz="0" izz="5e-5"/></inertial>
    <visual><origin rpy="1.5708 0 0"/><geometry><cylinder radius="0.0425" length="0.035"/></geometry><material name="tyre"/></visual>
    <collision><geometry><sphere radius="0.0425"/></geometry></collision>
  </link>
  <link name="wheel_front_right">
    <inertial><mass value="0.1"/><inertia ixx="5e-5" ixy="0" ixz="0" iyy="9e-5" iyz="0" izz="5e-5"/></inertial>
    <visual><origin rpy="1.5708 0 0"/><geometry><cylinder radius="0.0425" length="0.035"/></geometry><material name="tyre"/></visual>
    <collision><geometry><sphere radius="0.0425"/></geometry></collision>
  </link>
  <link name="wheel_rear_right">
    <inertial><mass value="0.1"/><inertia ixx="5e-5" ixy="0" ixz="0" iyy="9e-5" iyz="0" izz="5e-5"/></inertial>
    <visual><origin rpy="1.5708 0 0"/><geometry><cylinder radius="0.0425" length="0.035"/></geometry><material name="tyre"/></visual>
    <collision><geometry><sphere radius="0.0425"/></geometry></collision>
  </link>

  <joint name="wheel_front_left_joint" type="continuous">
    <parent link="base_link"/><child link="wheel_front_left"/>
    <origin xyz="0.055 0.0975 0"/><axis xyz="0 1 0"/>
  </joint>
  <joint name="wheel_rear_left_joint" type="continuous">
    <parent link="base_link"/><child link="wheel_rear_left"/>
    <origin xyz="-0.055 0.0975 0"/><axis xyz="0 1 0"/>
  </joint>
  <joint name="wheel_front_right_joint" type="continuous">
    <parent link="base_link"/><child link="wheel_front_right"/>
    <origin xyz="0.055 -0.0975 0"/><axis xyz="0 1 0"/>
  </joint>
  <joint name="wheel_rear_right_joint" type="continuous">
    <parent link="base_link"/><child link="wheel_rear_right"/>
    <origin xyz="-0.055 -0.0975 0"/><axis xyz="0 1 0"/>
  </joint>

  <!-- Turret: pan about z, then tilt, then the camera. -->
  <link name="pan_link">
    <inertial><origin xyz="0 0 0.05"/><mass value="0.25"/><inertia ixx="2e-4" ixy="0" ixz="0" iyy="2e-4" iyz="0" izz="1e-4"/></inertial>
    <visual><origin xyz="0 0 0.05"/><geometry><cylinder radius="0.02" length="0.10"/></geometry><material name="turret"/></visual>
  </link>
  <joint name="pan_joint" type="revolute">
    <parent link="base_link"/><child link="pan_link"/>
    <origin xyz="0.02 0 0.10"/><axis xyz="0 0 1"/>
    <limit lower="-1.5708" upper="1.5708" effort="5" velocity="1.0"/>
  </joint>

  <link name="tilt_link">
    <inertial><mass value="0.15"/><inertia ixx="5e-5" ixy="0" ixz="0" iyy="5e-5" iyz="0" izz="5e-5"/></inertial>
    <visual><geometry><box size="0.05 0.07 0.04"/></geometry><material name="turret"/></visual>
  </link>
  <joint name="tilt_joint" type="revolute">
    <parent link="pan_link"/><child link="tilt_link"/>
    <origin xyz="0 0 0.1075"/><axis xyz="0 -1 0"/>
    <limit lower="-0.5236" upper="0.5236" effort="5" velocity="1.0"/>
  </joint>

  <!-- The optical centre; the camera looks along this link's +x. -->
  <link name="camera_link">
    <inertial><mass value="0.01"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
    <visual><origin xyz="-0.01 0 0" rpy="0 1.5708 0"/><geometry><cylinder radius="0.012" length="0.02"/></geometry><material name="lens"/></visual>
  </link>
  <joint name="camera_joint" type="fixed">
    <parent link="tilt_link"/><child link="camera_link"/>
    <origin xyz="0.04 0 0"/>
  </joint>
</robot>
