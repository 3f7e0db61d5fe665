<!--
  Jackal: a Clearpath-Jackal-sized skid-steer ground robot for vamos-sim (an example plugin, not
  Clearpath's model). Built from MuJoCo primitives: a box chassis with a low belly and four sphere
  wheel colliders (vamos-sim places robots by their sphere feet / wheels, and MJX has no
  cylinder-heightfield collision). Sources and estimates: README.md in this package.
  Frame: x forward, y left, z up; the root body "base" carries a free joint; its origin is the
  wheel-axle height at rest (0.098 m above flat ground), midway between the axles.
  Every robot geom has contype=2 conaffinity=1: it touches the terrain, never the rest of the
  robot. No suspension: the Jackal's wheels are bolted to the chassis.
-->
<mujoco model="jackal">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.005" integrator="implicitfast" cone="elliptic" impratio="1"/>

  <default>
    <default class="jackal">
      <geom contype="2" conaffinity="1" condim="3" friction="1.0 0.005 0.0001"
            rgba="0.95 0.75 0.1 1"/>
      <default class="spin">
        <joint type="hinge" axis="0 1 0" armature="0.005" damping="0.01"
               actuatorfrcrange="-6 6"/>
        <velocity kv="10.0" ctrlrange="-25 25" forcerange="-6 6"/>
      </default>
      <default class="wheel">
        <geom type="sphere" size="0.098" mass="0.5" rgba="0.1 0.1 0.1 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="base" pos="0 0 0.1" childclass="jackal">
      <freejoint name="root"/>
      <!-- chassis: 0.42 x 0.30 m, underside 0.065 m above the ground (its clearance), top 0.25 m;
           15 kg with batteries, motors and compute -->
      <geom name="chassis" type="box" size="0.21 0.15 0.0925" pos="0 0 0.059" mass="15.0"/>
      <!-- bumpers: 0.508 m bumper to bumper, lower edge at the belly's 0.065 m -->
      <geom name="front_bumper" type="box" size="0.022 0.15 0.05" pos="0.232 0 0.017"
            mass="0.0"/>
      <geom name="rear_bumper" type="box" size="0.022 0.15 0.05" pos="-0.232 0 0.017"
            mass="0.0"/>
      <site name="imu" pos="0 0 0"/>

      <body name="front_left_wheel" pos="0.131 0.188 0">
        <joint name="front_left_spin" class="spin"/>
        <geom name="front_left_wheel" class="wheel"/>
      </body>
      <body name="front_right_wheel" pos="0.131 -0.188 0">
        <joint name="front_right_spin" class="spin"/>
        <geom name="front_right_wheel" class="wheel"/>
      </body>
      <body name="rear_left_wheel" pos="-0.131 0.188 0">
        <joint name="rear_left_spin" class="spin"/>
        <geom name="rear_left_wheel" class="wheel"/>
      </body>
      <body name="rear_right_wheel" pos="-0.131 -0.188 0">
        <joint name="rear_right_spin" class="spin"/>
        <geom name="rear_right_wheel" class="wheel"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <velocity name="front_left_motor" joint="front_left_spin" class="spin"/>
    <velocity name="front_right_motor" joint="front_right_spin" class="spin"/>
    <velocity name="rear_left_motor" joint="rear_left_spin" class="spin"/>
    <velocity name="rear_right_motor" joint="rear_right_spin" class="spin"/>
  </actuator>
</mujoco>
