<!--
  Hound: a 1/10-scale four-wheel-drive off-road car of UW HOUND's class (Traxxas-sized chassis),
  built from primitives so that it runs under MJX: sphere wheel colliders (MJX has no
  cylinder-heightfield collision), a box chassis and a front/rear bumper that sticks out past the
  tyres (so a step taller than the bumper's lower edge is met by the bumper, not climbed by the
  tyre). Sources and estimates: assets/README.md.
  Frame: x forward, y left, z up; the root body "base" carries a free joint; its origin is the
  chassis centre, 0.04 m above the wheel axles. Every robot geom has contype=2 conaffinity=1:
  it touches the terrain, never the rest of the car.
  Per corner: hub (slide joint along z: spring-damper suspension) -> [front: knuckle (hinge about
  z: steering)] -> wheel (hinge about y: drive).
-->
<mujoco model="hound">
  <compiler angle="radian" autolimits="true"/>
  <!-- impratio 1 (MuJoCo's default), not Spot's 10: the same step/ramp/wall/drive outcomes, and
       driving costs ~1/3 less solver time (assets/README.md) -->
  <option timestep="0.005" integrator="implicitfast" cone="elliptic" impratio="1"/>

  <default>
    <default class="hound">
      <geom contype="2" conaffinity="1" condim="3" friction="1.0 0.005 0.0001"
            rgba="0.2 0.3 0.8 1"/>
      <default class="susp">
        <!-- q = 0 at static load: springref = -(sprung weight per corner) / stiffness -->
        <joint type="slide" axis="0 0 1" range="-0.04 0.04" stiffness="400" springref="-0.0184"
               damping="20" armature="0.01"/>
      </default>
      <default class="steer">
        <joint type="hinge" axis="0 0 1" range="-0.45 0.45" armature="0.002" damping="0.05"
               actuatorfrcrange="-1.5 1.5"/>
        <position kp="8" kv="0.2" ctrlrange="-0.45 0.45" forcerange="-1.5 1.5"/>
      </default>
      <default class="spin">
        <joint type="hinge" axis="0 1 0" armature="0.0005" damping="0.001"
               actuatorfrcrange="-0.8 0.8"/>
        <velocity kv="0.5" ctrlrange="-60 60" forcerange="-0.8 0.8"/>
      </default>
      <default class="wheel">
        <geom type="sphere" size="0.06" mass="0.15" rgba="0.1 0.1 0.1 1"/>
      </default>
      <default class="hub">
        <geom type="sphere" size="0.015" mass="0.1" contype="0" conaffinity="0"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="base" pos="0 0 0.12" childclass="hound">
      <freejoint name="root"/>
      <!-- 0.40 x 0.18 x 0.08 m chassis tub with battery, compute and body shell: 3.0 kg -->
      <geom name="chassis" type="box" size="0.20 0.09 0.04" mass="3.0"/>
      <!-- bumpers: 0.06 m ahead of (behind) the tyres, lower edge 0.07 m above flat ground -->
      <geom name="front_bumper" type="box" size="0.03 0.12 0.035" pos="0.23 0 0.005" mass="0.0"/>
      <geom name="rear_bumper" type="box" size="0.03 0.12 0.035" pos="-0.23 0 0.005" mass="0.0"/>
      <site name="imu" pos="0 0 0"/>

      <body name="fl_hub" pos="0.165 0.15 -0.04">
        <joint name="fl_susp" class="susp"/>
        <geom class="hub"/>
        <body name="fl_knuckle">
          <joint name="fl_steer" class="steer"/>
          <geom class="hub" mass="0.01"/>
          <body name="fl_wheel">
            <joint name="fl_spin" class="spin"/>
            <geom name="fl_wheel" class="wheel"/>
          </body>
        </body>
      </body>
      <body name="fr_hub" pos="0.165 -0.15 -0.04">
        <joint name="fr_susp" class="susp"/>
        <geom class="hub"/>
        <body name="fr_knuckle">
          <joint name="fr_steer" class="steer"/>
          <geom class="hub" mass="0.01"/>
          <body name="fr_wheel">
            <joint name="fr_spin" class="spin"/>
            <geom name="fr_wheel" class="wheel"/>
          </body>
        </body>
      </body>
      <body name="rl_hub" pos="-0.165 0.15 -0.04">
        <joint name="rl_susp" class="susp"/>
        <geom class="hub"/>
        <body name="rl_wheel">
          <joint name="rl_spin" class="spin"/>
          <geom name="rl_wheel" class="wheel"/>
        </body>
      </body>
      <body name="rr_hub" pos="-0.165 -0.15 -0.04">
        <joint name="rr_susp" class="susp"/>
        <geom class="hub"/>
        <body name="rr_wheel">
          <joint name="rr_spin" class="spin"/>
          <geom name="rr_wheel" class="wheel"/>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position name="fl_steer" joint="fl_steer" class="steer"/>
    <position name="fr_steer" joint="fr_steer" class="steer"/>
    <velocity name="fl_drive" joint="fl_spin" class="spin"/>
    <velocity name="fr_drive" joint="fr_spin" class="spin"/>
    <velocity name="rl_drive" joint="rl_spin" class="spin"/>
    <velocity name="rr_drive" joint="rr_spin" class="spin"/>
  </actuator>
</mujoco>
