<?xml version="1.0"?>
<!--
  2-DOF upper-limb exoskeleton (right arm): shoulder flexion/extension and elbow flexion,
  moving in the sagittal plane (world x forward, world z up) under gravity.

  Joint angles are zero with the arm hanging straight down; positive angles are flexion
  (the link swings forward and up). Both joint axes are -y, so a positive angle turns the
  link from -z toward +x.

  Link geometry (chosen to resemble an adjustable upper-limb rehabilitation exoskeleton):
    upper_arm: shoulder to elbow 0.30 m, 1.6 kg (aluminium tube, cuff and the elbow motor),
               centre of mass 0.13 m below the shoulder.
    forearm:   elbow to the handle (force sensor) 0.28 m, 0.9 kg, centre of mass 0.10 m
               below the elbow.
  The subject's upper arm, forearm and hand are added to these links at build time
  (drake_exo/exoskeleton.py, from models/anthropometry.yaml and models/subjects.yaml).

  Joint damping is the paper's M_v (viscous friction of the drive and the soft tissue).
  Effort limits are the actuators' peak torques; position limits the mechanical stops.
-->
<robot name="exoskeleton">
  <link name="base">
    <visual>
      <origin xyz="0 0.06 0" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.05" length="0.08"/></geometry>
      <material name="grey"><color rgba="0.4 0.4 0.45 1"/></material>
    </visual>
  </link>

  <link name="upper_arm">
    <inertial>
      <origin xyz="0 0 -0.13" rpy="0 0 0"/>
      <mass value="1.6"/>
      <inertia ixx="0.0140" ixy="0" ixz="0" iyy="0.0140" iyz="0" izz="0.0010"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.15" rpy="0 0 0"/>
      <geometry><cylinder radius="0.025" length="0.30"/></geometry>
      <material name="blue"><color rgba="0.2 0.35 0.8 1"/></material>
    </visual>
    <!-- The elbow motor, on the joint axis (y). -->
    <visual>
      <origin xyz="0 0.04 -0.30" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.04" length="0.06"/></geometry>
      <material name="grey"><color rgba="0.4 0.4 0.45 1"/></material>
    </visual>
  </link>

  <link name="forearm">
    <inertial>
      <origin xyz="0 0 -0.10" rpy="0 0 0"/>
      <mass value="0.9"/>
      <inertia ixx="0.0065" ixy="0" ixz="0" iyy="0.0065" iyz="0" izz="0.0005"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.14" rpy="0 0 0"/>
      <geometry><cylinder radius="0.02" length="0.28"/></geometry>
      <material name="orange"><color rgba="0.9 0.5 0.1 1"/></material>
    </visual>
  </link>

  <!-- The handle, where the subject grips and the 2-axis force sensor sits. -->
  <link name="handle">
    <visual>
      <origin xyz="0 0 0" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.015" length="0.10"/></geometry>
      <material name="black"><color rgba="0.1 0.1 0.1 1"/></material>
    </visual>
  </link>

  <joint name="shoulder" type="revolute">
    <parent link="base"/>
    <child link="upper_arm"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-0.8" upper="2.6" effort="60" velocity="4.0"/>
    <dynamics damping="0.5"/>
  </joint>

  <joint name="elbow" type="revolute">
    <parent link="upper_arm"/>
    <child link="forearm"/>
    <origin xyz="0 0 -0.30" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0.05" upper="2.4" effort="40" velocity="4.0"/>
    <dynamics damping="0.3"/>
  </joint>

  <joint name="handle_weld" type="fixed">
    <parent link="forearm"/>
    <child link="handle"/>
    <origin xyz="0 0 -0.28" rpy="0 0 0"/>
  </joint>

  <transmission type="SimpleTransmission" name="shoulder_transmission">
    <actuator name="shoulder_motor"/>
    <joint name="shoulder"/>
    <mechanicalReduction>1</mechanicalReduction>
  </transmission>
  <transmission type="SimpleTransmission" name="elbow_transmission">
    <actuator name="elbow_motor"/>
    <joint name="elbow"/>
    <mechanicalReduction>1</mechanicalReduction>
  </transmission>
</robot>
