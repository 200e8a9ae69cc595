<!-- aoustin7: planar 7-link point-foot biped of Aoustin & Formal'skii (2008), sec. II-C.
     Every number is listed with its source in README.md (the model card), table "Parameters".
     This file carries the `winter` parameter set; gaitsim.models builds `printed` and
     `decimal` from it with mujoco.MjSpec. Frames: x forward, z up, hinges about +y. -->
<mujoco model="aoustin7">
  <compiler angle="radian" autolimits="true" inertiafromgeom="false"/>

  <option timestep="0.001" integrator="implicitfast" cone="elliptic"/>

  <default>
    <default class="aoustin7">
      <site group="4" size="0.008" rgba="1 0.3 0.1 1"/>
      <default class="visual">
        <geom type="capsule" contype="0" conaffinity="0" group="2" density="0"/>
      </default>
      <default class="collision">
        <!-- point foot: sphere of radius 5 mm whose bottom is at the printed leg length -->
        <geom type="sphere" size="0.005" contype="1" conaffinity="2" condim="3" group="3"
              friction="1.0 0.005 0.0001" rgba="0.2 0.2 0.2 1"/>
      </default>
      <default class="free">
        <joint limited="false" damping="0" armature="0"/>
      </default>
      <default class="leg">
        <joint type="hinge" axis="0 1 0" damping="0" armature="0" frictionloss="0"/>
        <motor ctrllimited="false"/>
      </default>
      <default class="arm">
        <joint type="hinge" axis="0 1 0" damping="0" armature="0" frictionloss="0"/>
        <motor ctrllimited="false"/>
      </default>
    </default>
  </default>

  <worldbody>
    <!-- standing pose at qpos0: hip at l1 + l2 = 0.907 m, point-foot bottoms at z = 0 -->
    <body name="trunk" pos="0 0 0.907" childclass="aoustin7">
      <joint name="rootx" class="free" type="slide" axis="1 0 0"/>
      <joint name="rootz" class="free" type="slide" axis="0 0 1"/>
      <joint name="rooty" class="free" type="hinge" axis="0 1 0"/>
      <!-- m3, s3 = 0.386 m above the hip, B3 (winter) -->
      <inertial pos="0 0 0.386" mass="41.1" diaginertia="2.64 2.64 0.264"/>
      <geom name="trunk" class="visual" size="0.09" fromto="0 0 0.05 0 0 0.625" rgba="0.55 0.6 0.75 1"/>
      <site name="hip" pos="0 0 0"/>
      <site name="shoulder" pos="0 0 0.35"/>
      <body name="left_thigh" pos="0 0.1 0">
        <joint name="left_hip" class="leg"/>
        <inertial pos="0 0 -0.18" mass="8.6" diaginertia="0.151 0.151 0.0151"/>
        <geom name="left_thigh" class="visual" size="0.06" fromto="0 0 0 0 0 -0.41" rgba="0.35 0.55 0.85 1"/>
        <body name="left_shin" pos="0 0 -0.41">
          <joint name="left_knee" class="leg"/>
          <inertial pos="0 0 -0.324" mass="4.6" diaginertia="0.0521 0.0521 0.00521"/>
          <geom name="left_shin" class="visual" size="0.045" fromto="0 0 0 0 0 -0.492" rgba="0.35 0.55 0.85 1"/>
          <geom name="left_tip" class="collision" pos="0 0 -0.492"/>
          <site name="left_tip" pos="0 0 -0.497"/>
        </body>
      </body>
      <body name="right_thigh" pos="0 -0.1 0">
        <joint name="right_hip" class="leg"/>
        <inertial pos="0 0 -0.18" mass="8.6" diaginertia="0.151 0.151 0.0151"/>
        <geom name="right_thigh" class="visual" size="0.06" fromto="0 0 0 0 0 -0.41" rgba="0.85 0.45 0.35 1"/>
        <body name="right_shin" pos="0 0 -0.41">
          <joint name="right_knee" class="leg"/>
          <inertial pos="0 0 -0.324" mass="4.6" diaginertia="0.0521 0.0521 0.00521"/>
          <geom name="right_shin" class="visual" size="0.045" fromto="0 0 0 0 0 -0.492" rgba="0.85 0.45 0.35 1"/>
          <geom name="right_tip" class="collision" pos="0 0 -0.492"/>
          <site name="right_tip" pos="0 0 -0.497"/>
        </body>
      </body>
      <body name="left_arm" pos="0 0.22 0.35">
        <joint name="left_shoulder" class="arm"/>
        <!-- m6 (winter: 5 % of body mass), s6 = 0.33 m below the shoulder, B6 (winter) -->
        <inertial pos="0 0 -0.33" mass="3.75" diaginertia="0.1725 0.1725 0.01725"/>
        <geom name="left_arm" class="visual" size="0.04" fromto="0 0 0 0 0 -0.66" rgba="0.35 0.55 0.85 1"/>
        <site name="left_hand" pos="0 0 -0.66"/>
      </body>
      <body name="right_arm" pos="0 -0.22 0.35">
        <joint name="right_shoulder" class="arm"/>
        <inertial pos="0 0 -0.33" mass="3.75" diaginertia="0.1725 0.1725 0.01725"/>
        <geom name="right_arm" class="visual" size="0.04" fromto="0 0 0 0 0 -0.66" rgba="0.85 0.45 0.35 1"/>
        <site name="right_hand" pos="0 0 -0.66"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="left_hip" joint="left_hip" class="leg"/>
    <motor name="left_knee" joint="left_knee" class="leg"/>
    <motor name="right_hip" joint="right_hip" class="leg"/>
    <motor name="right_knee" joint="right_knee" class="leg"/>
    <motor name="left_shoulder" joint="left_shoulder" class="arm"/>
    <motor name="right_shoulder" joint="right_shoulder" class="arm"/>
  </actuator>

  <sensor>
    <contact name="left_foot_contact" geom1="left_tip" data="found force torque pos" reduce="netforce"/>
    <contact name="right_foot_contact" geom1="right_tip" data="found force torque pos" reduce="netforce"/>
    <subtreecom name="com" body="trunk"/>
  </sensor>

  <keyframe>
    <!-- gait boundary pose: straight legs, tips a half-step L = 0.45 m apart (left leg in front),
         each leg asin(0.225/0.907) = 14.36 deg from vertical, hip at 0.8786 m, trunk vertical,
         arms along the trunk -->
    <key name="home" qpos="0 -0.028351037102985 0 -0.250688051508857 0 0.250688051508857 0 0 0"/>
  </keyframe>
</mujoco>
