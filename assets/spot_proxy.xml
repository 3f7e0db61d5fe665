<!--
  Spot-proxy: a 12-DoF quadruped with Boston Dynamics Spot's proportions, built from primitives
  (box torso, capsule legs, sphere feet) so that it simulates fast and runs under MJX.
  Sources of every dimension: assets/README.md. Frame: x forward, y left, z up; the root body
  "base" carries a free joint. No floor, no terrain: vamos_sim.sim.build_scene adds those.
  Collision filtering: every robot geom has contype=2 conaffinity=1, so robot geoms touch the
  terrain (contype=1 conaffinity=1) but never each other.
-->
<mujoco model="spot_proxy">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.005" integrator="implicitfast" cone="elliptic" impratio="10"/>

  <default>
    <default class="spot">
      <geom contype="2" conaffinity="1" condim="3" friction="1.0 0.005 0.0001"
            rgba="0.95 0.75 0.2 1"/>
      <!-- armature: reflected rotor inertia of a geared leg motor (estimate) -->
      <joint type="hinge" armature="0.02" damping="0.5" frictionloss="0.1"/>
      <position kp="400" kv="10" inheritrange="1"/>
      <default class="hx">
        <joint axis="1 0 0" range="-0.785 0.785" actuatorfrcrange="-45 45"/>
        <position forcerange="-45 45"/>
      </default>
      <default class="hy">
        <joint axis="0 1 0" range="-0.9 2.3" actuatorfrcrange="-45 45"/>
        <position forcerange="-45 45"/>
      </default>
      <default class="kn">
        <joint axis="0 1 0" range="-2.79 -0.25" actuatorfrcrange="-115 115"/>
        <position forcerange="-115 115"/>
      </default>
      <default class="thigh">
        <geom type="capsule" size="0.045" fromto="0 0 0 0 0 -0.33" mass="1.6"/>
      </default>
      <default class="shank">
        <geom type="capsule" size="0.025" fromto="0 0 0 0 0 -0.30" mass="0.3"/>
      </default>
      <default class="foot">
        <!-- solref 0.01 s (2 timesteps; MuJoCo default 0.02): a stiffer foot-ground contact. At the
             default a foot striking a tread at 2-4 m/s sank v * 0.02 s = 4-8 cm, past its own
             radius, and the hfield prisms trapped it (side-wall contacts; the trot could not
             walk down stairs). Spot's rubber foot gives millimetres. -->
        <geom type="sphere" size="0.035" pos="0 0 -0.35" mass="0.1" friction="1.0 0.02 0.01"
              solref="0.01 1"
              rgba="0.1 0.1 0.1 1"/>
      </default>
      <default class="hip">
        <geom type="capsule" size="0.05" fromto="0 -0.04 0 0 0.04 0" mass="1.0"
              rgba="0.1 0.1 0.1 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="base" pos="0 0 0.55" childclass="spot">
      <freejoint name="root"/>
      <!-- torso: 1.00 x 0.24 x 0.18 m collision box (the legs span the rest of the 1.1 x 0.5 m
           footprint); 20 kg incl. battery and compute -->
      <geom name="torso" type="box" size="0.50 0.12 0.09" mass="20.0"/>
      <site name="imu" pos="0 0 0"/>

      <body name="fl_hip" pos="0.29785 0.055 0">
        <joint name="fl_hx" class="hx"/>
        <geom class="hip"/>
        <body name="fl_uleg" pos="0 0.1108 0">
          <joint name="fl_hy" class="hy"/>
          <geom name="fl_thigh" class="thigh"/>
          <body name="fl_lleg" pos="0.0 0 -0.33">
            <joint name="fl_kn" class="kn"/>
            <geom name="fl_shank" class="shank"/>
            <geom name="fl_foot" class="foot"/>
          </body>
        </body>
      </body>

      <body name="fr_hip" pos="0.29785 -0.055 0">
        <joint name="fr_hx" class="hx"/>
        <geom class="hip"/>
        <body name="fr_uleg" pos="0 -0.1108 0">
          <joint name="fr_hy" class="hy"/>
          <geom name="fr_thigh" class="thigh"/>
          <body name="fr_lleg" pos="0.0 0 -0.33">
            <joint name="fr_kn" class="kn"/>
            <geom name="fr_shank" class="shank"/>
            <geom name="fr_foot" class="foot"/>
          </body>
        </body>
      </body>

      <body name="hl_hip" pos="-0.29785 0.055 0">
        <joint name="hl_hx" class="hx"/>
        <geom class="hip"/>
        <body name="hl_uleg" pos="0 0.1108 0">
          <joint name="hl_hy" class="hy"/>
          <geom name="hl_thigh" class="thigh"/>
          <body name="hl_lleg" pos="0.0 0 -0.33">
            <joint name="hl_kn" class="kn"/>
            <geom name="hl_shank" class="shank"/>
            <geom name="hl_foot" class="foot"/>
          </body>
        </body>
      </body>

      <body name="hr_hip" pos="-0.29785 -0.055 0">
        <joint name="hr_hx" class="hx"/>
        <geom class="hip"/>
        <body name="hr_uleg" pos="0 -0.1108 0">
          <joint name="hr_hy" class="hy"/>
          <geom name="hr_thigh" class="thigh"/>
          <body name="hr_lleg" pos="0.0 0 -0.33">
            <joint name="hr_kn" class="kn"/>
            <geom name="hr_shank" class="shank"/>
            <geom name="hr_foot" class="foot"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position name="fl_hx" joint="fl_hx" class="hx"/>
    <position name="fl_hy" joint="fl_hy" class="hy"/>
    <position name="fl_kn" joint="fl_kn" class="kn"/>
    <position name="fr_hx" joint="fr_hx" class="hx"/>
    <position name="fr_hy" joint="fr_hy" class="hy"/>
    <position name="fr_kn" joint="fr_kn" class="kn"/>
    <position name="hl_hx" joint="hl_hx" class="hx"/>
    <position name="hl_hy" joint="hl_hy" class="hy"/>
    <position name="hl_kn" joint="hl_kn" class="kn"/>
    <position name="hr_hx" joint="hr_hx" class="hx"/>
    <position name="hr_hy" joint="hr_hy" class="hy"/>
    <position name="hr_kn" joint="hr_kn" class="kn"/>
  </actuator>

</mujoco>
