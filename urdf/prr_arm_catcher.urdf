<?xml version="1.0"?>
<!--
  A planar PRR arm: a carriage on X rails (prismatic), then a shoulder and an elbow
  (revolute), both links 1.0 m long; this variant carries a catcher (below).

  The arm is described in its own XY plane: the rails run along local x, the arm lifts
  along local y, and every joint axis is local z.  The fixed joint "world_to_rails" turns
  that plane into the world XZ plane (roll pi/2 about world X: local y becomes world z,
  local z becomes world -y).  No origin below has a local z offset, so the arm's plane is
  world Y = 0 exactly.

  lesson_lib reads link lengths, joint limits and the base pose from this file; nothing
  restates them.  URDF has no field for acceleration limits, so each moving joint carries
  one in an <acceleration limit="..."/> element, which URDF parsers (PyBullet's among
  them) ignore.

  The efforts are the motors' limits (N for the slider, N m for shoulder and elbow), used
  when the arm is torque-controlled (lesson 10).  Each is the largest force or torque the
  MPC's box limits can ask for anywhere in the workspace (the arm's inverse dynamics with
  these inertias at every corner of the velocity and acceleration boxes: 73 N, 48.5 N m and
  12.1 N m, lesson_lib.world.motors.torque_envelope) with a third more on top for the feedback
  that corrects tracking errors: 100 N, 65 N m, 16 N m.  For scale: a Franka Panda's larger
  joints give 87 N m, its wrist joints 12 N m.  The write-up's ideal velocity-controlled
  motors ignore them (they push with up to 500, lesson_lib.world.sim.IDEAL_MOTOR_FORCE).
-->
<robot name="prr_arm">
  <material name="rail_grey"><color rgba="0.55 0.55 0.6 1"/></material>
  <material name="carriage_blue"><color rgba="0.2 0.4 0.8 1"/></material>
  <material name="link_orange"><color rgba="0.95 0.55 0.15 1"/></material>
  <material name="ee_red"><color rgba="0.85 0.1 0.1 1"/></material>

  <link name="world"/>

  <joint name="world_to_rails" type="fixed">
    <parent link="world"/>
    <child link="rails"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
  </joint>

  <link name="rails">
    <visual>
      <origin xyz="0 0.015 0"/>
      <geometry><box size="4.4 0.03 0.08"/></geometry>
      <material name="rail_grey"/>
    </visual>
    <inertial><mass value="0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>
  </link>

  <joint name="slider" type="prismatic">
    <parent link="rails"/>
    <child link="carriage"/>
    <origin xyz="0 0.06 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-2.0" upper="2.0" velocity="2.0" effort="100"/>
    <acceleration limit="4.0"/>
  </joint>

  <link name="carriage">
    <visual>
      <origin xyz="0 -0.02 0"/>
      <geometry><box size="0.2 0.06 0.12"/></geometry>
      <material name="carriage_blue"/>
    </visual>
    <inertial><mass value="2.0"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
  </link>

  <joint name="shoulder" type="revolute">
    <parent link="carriage"/>
    <child link="upper_arm"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.05" upper="2.0" velocity="5.0" effort="65"/>
    <acceleration limit="10.0"/>
  </joint>

  <link name="upper_arm">
    <visual>
      <origin xyz="0.5 0 0"/>
      <geometry><box size="1.0 0.05 0.05"/></geometry>
      <material name="link_orange"/>
    </visual>
    <inertial>
      <origin xyz="0.5 0 0"/>
      <mass value="1.0"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.084" iyz="0" izz="0.084"/>
    </inertial>
  </link>

  <joint name="elbow" type="revolute">
    <parent link="upper_arm"/>
    <child link="forearm"/>
    <origin xyz="1.0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.09" upper="-0.05" velocity="5.0" effort="16"/>
    <acceleration limit="10.0"/>
  </joint>

  <link name="forearm">
    <visual>
      <origin xyz="0.5 0 0"/>
      <geometry><box size="1.0 0.04 0.04"/></geometry>
      <material name="link_orange"/>
    </visual>
    <inertial>
      <origin xyz="0.5 0 0"/>
      <mass value="0.5"/><inertia ixx="0.0005" ixy="0" ixz="0" iyy="0.042" iyz="0" izz="0.042"/>
    </inertial>
  </link>

  <joint name="end_effector_mount" type="fixed">
    <parent link="forearm"/>
    <child link="end_effector"/>
    <origin xyz="1.0 0 0" rpy="0 0 0"/>
  </joint>

  <link name="end_effector">
    <visual>
      <geometry><sphere radius="0.04"/></geometry>
      <material name="ee_red"/>
    </visual>
    <inertial><mass value="0.05"/><inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/></inertial>
  </link>

  <!-- The catcher (lesson 11): a square cup on the tool flange, everything else as in
       prr_arm.urdf.  Its opening lies in the arm's plane and faces the incoming ball (the
       flange's local -z is world +y); its back plate is 0.15 m behind the plane; its walls
       are 0.01 m thick with a 0.22 m square inside, and a 0.01 m lip around the opening
       leaves 0.20 m: the 6 cm ball with 7 cm to spare on each side.  The lip is what keeps a
       ball that bounced off the back plate from rolling out along the bottom wall.
       Why so wide (lesson 11): the ball needs (2 r + lip) / |vy| = 0.07 m / |vy| to pass the
       lip, and meanwhile it drifts across the opening at its in-plane speed relative to the
       cup.  With clearance c (opening half-width less the radius) it gets in when that
       drift stays under 2 c, a relative speed of at most 2 c |vy| / 0.07 m per axis; the
       throws' vy of 2-4 m/s and the relative speeds the arm's limits leave after velocity
       matching (2-4 m/s) need c = 7 cm.  (A 0.10 m opening, c = 2 cm, took 1-2 m/s.)
       Contact: restitution 0.1 (a foam-lined cup; PyBullet multiplies it by the ball's 0.75,
       so an impact keeps 7.5 % of its normal speed), friction 0.8, rolling and spinning
       friction 0.05 (as on the ball; without them the ball rolls on in the cup, and the
       judge wants it at rest 0.5 s after the crossing).  tests/test_catcher.py
       measures what these give: a ball thrown straight in at 3 or 5 m/s, up to 6 cm off the
       middle, stays in; one aimed at the rim bounces off.  Mass 0.3 kg.  Only the catcher
       has collision shapes: the arm's links cannot touch the ball. -->
  <joint name="catcher_mount" type="fixed">
    <parent link="end_effector"/>
    <child link="catcher"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="catcher">
    <contact><lateral_friction value="0.8"/><rolling_friction value="0.05"/><spinning_friction value="0.05"/><restitution value="0.1"/></contact>
    <visual><origin xyz="0 0 0.155"/><geometry><box size="0.24 0.24 0.01"/></geometry><material name="ee_red"/></visual>
    <collision><origin xyz="0 0 0.155"/><geometry><box size="0.24 0.24 0.01"/></geometry></collision>
    <visual><origin xyz="0.115 0 0.075"/><geometry><box size="0.01 0.22 0.15"/></geometry><material name="ee_red"/></visual>
    <collision><origin xyz="0.115 0 0.075"/><geometry><box size="0.01 0.22 0.15"/></geometry></collision>
    <visual><origin xyz="-0.115 0 0.075"/><geometry><box size="0.01 0.22 0.15"/></geometry><material name="ee_red"/></visual>
    <collision><origin xyz="-0.115 0 0.075"/><geometry><box size="0.01 0.22 0.15"/></geometry></collision>
    <visual><origin xyz="0 0.115 0.075"/><geometry><box size="0.22 0.01 0.15"/></geometry><material name="ee_red"/></visual>
    <collision><origin xyz="0 0.115 0.075"/><geometry><box size="0.22 0.01 0.15"/></geometry></collision>
    <visual><origin xyz="0 -0.115 0.075"/><geometry><box size="0.22 0.01 0.15"/></geometry><material name="ee_red"/></visual>
    <collision><origin xyz="0 -0.115 0.075"/><geometry><box size="0.22 0.01 0.15"/></geometry></collision>
    <collision><origin xyz="0.105 0 0.005"/><geometry><box size="0.01 0.22 0.01"/></geometry></collision>
    <collision><origin xyz="-0.105 0 0.005"/><geometry><box size="0.01 0.22 0.01"/></geometry></collision>
    <collision><origin xyz="0 0.105 0.005"/><geometry><box size="0.22 0.01 0.01"/></geometry></collision>
    <collision><origin xyz="0 -0.105 0.005"/><geometry><box size="0.22 0.01 0.01"/></geometry></collision>
    <inertial><origin xyz="0 0 0.09"/><mass value="0.3"/><inertia ixx="3e-3" ixy="0" ixz="0" iyy="3e-3" iyz="0" izz="3e-3"/></inertial>
  </link>
</robot>
