<?xml version="1.0"?>
<!-- The thrown ball: a 3 cm sphere.  lesson_lib sets its damping to zero after loading
     (PyBullet damps every body by default) and turns its collisions off so that the
     miss can be measured rather than bounced off; catching (lesson 11) turns them on.
     Contact: restitution 0.75, a tennis ball's (the ITF's rule, a rebound of 135-147 cm
     from 254 cm, is a coefficient of 0.73-0.76); friction 0.6; rolling and spinning
     friction 0.05, as on the catcher's foam (Bullet combines the two bodies' values):
     without them a ball rolls in the cup for as long as nothing stops it. -->
<robot name="ball">
  <material name="ball_green"><color rgba="0.1 0.75 0.2 1"/></material>
  <link name="ball">
    <visual><geometry><sphere radius="0.03"/></geometry><material name="ball_green"/></visual>
    <collision><geometry><sphere radius="0.03"/></geometry></collision>
    <contact><lateral_friction value="0.6"/><rolling_friction value="0.05"/><spinning_friction value="0.05"/><restitution value="0.75"/></contact>
    <inertial><mass value="0.057"/><inertia ixx="2.05e-5" ixy="0" ixz="0" iyy="2.05e-5" iyz="0" izz="2.05e-5"/></inertial>
  </link>
</robot>
