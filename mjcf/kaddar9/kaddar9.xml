<!-- kaddar9: planar 9-link biped with feet (HYDROID), Kaddar, Aoustin & Chevallereau (2015),
     Table 1. Every number is listed with its source in README.md (the model card), "Parameters".
     This file is the `active` variant without shoulder spring; gaitsim.models builds `bound`,
     `passive` and a shoulder spring k from it with mujoco.MjSpec.
     Frames: x forward, z up, hinges about +y; the trunk origin is the hip. -->
<mujoco model="kaddar9">
  <compiler angle="radian" autolimits="true" inertiafromgeom="false"/>

  <!-- 0.5 ms and a 10 ms contact time constant: the double support's verdicts converged in the
       contact's stiffness (README.md, "The contact model: a convergence study") -->
  <option timestep="0.0005" integrator="implicitfast" cone="elliptic"/>

  <default>
    <default class="kaddar9">
      <site group="4" size="0.008" rgba="1 0.3 0.1 1"/>
      <default class="visual">
        <geom type="capsule" contype="0" conaffinity="0" group="2" density="0"/>
      </default>
      <default class="collision">
        <!-- heel and toe contact points: spheres of radius 0.5 mm whose bottoms lie on the sole -->
        <geom type="sphere" size="0.0005" contype="1" conaffinity="2" condim="3" group="3"
              friction="0.7 0.005 0.0001" solref="0.01 1" rgba="0.2 0.2 0.2 1"/>
      </default>
      <default class="free">
        <joint limited="false" damping="0" armature="0"/>
      </default>
      <default class="leg">
        <joint type="hinge" axis="0 1 0" damping="0" armature="0" frictionloss="0"/>
        <motor ctrllimited="false"/>
      </default>
      <default class="arm">
        <!-- shoulder spring reference: the arm along the trunk axis (qpos = 0) -->
        <joint type="hinge" axis="0 1 0" damping="0" armature="0" frictionloss="0"
               stiffness="0" springref="0"/>
        <motor ctrllimited="false"/>
      </default>
    </default>
  </default>

  <worldbody>
    <!-- standing pose at qpos0: hip at h_p + 2 x 0.392 = 0.84825 m, soles at z = 0 -->
    <body name="trunk" pos="0 0 0.84825" childclass="kaddar9">
      <joint name="rootx" class="free" type="slide" axis="1 0 0"/>
      <joint name="rootz" class="free" type="slide" axis="0 0 1"/>
      <joint name="rooty" class="free" type="hinge" axis="0 1 0"/>
      <!-- trunk+head: 24.97 kg, COM 0.2013 m above the hip, 0.6848 kg m^2 -->
      <inertial pos="0 0 0.2013" mass="24.97" diaginertia="0.6848 0.6848 0.06848"/>
      <geom name="trunk" class="visual" size="0.08" fromto="0 0 0.04 0 0 0.5428" rgba="0.55 0.6 0.75 1"/>
      <site name="hip" pos="0 0 0"/>
      <site name="shoulder" pos="0 0 0.29"/>
      <body name="left_thigh" pos="0 0.09 0">
        <joint name="left_hip" class="leg"/>
        <inertial pos="0 0 -0.1685" mass="5.025" diaginertia="0.0664 0.0664 0.00664"/>
        <geom name="left_thigh" class="visual" size="0.05" fromto="0 0 0 0 0 -0.392" rgba="0.35 0.55 0.85 1"/>
        <body name="left_shin" pos="0 0 -0.392">
          <joint name="left_knee" class="leg"/>
          <inertial pos="0 0 -0.1685" mass="2.188" diaginertia="0.0276 0.0276 0.00276"/>
          <geom name="left_shin" class="visual" size="0.04" fromto="0 0 0 0 0 -0.392" rgba="0.35 0.55 0.85 1"/>
          <body name="left_foot" pos="0 0 -0.392">
            <joint name="left_ankle" class="leg"/>
            <inertial pos="0.0135 0 -0.03212" mass="0.678" diaginertia="0.00175 0.00175 0.000175"/>
            <geom name="left_foot" class="visual" type="box" size="0.1035 0.04 0.025" pos="0.0315 0 -0.03925"
                  rgba="0.35 0.55 0.85 1"/>
            <geom name="left_heel" class="collision" pos="-0.072 0 -0.06375"/>
            <geom name="left_toe" class="collision" pos="0.135 0 -0.06375"/>
            <site name="left_ankle" pos="0 0 0"/>
            <site name="left_heel" pos="-0.072 0 -0.06425"/>
            <site name="left_toe" pos="0.135 0 -0.06425"/>
          </body>
        </body>
      </body>
      <body name="right_thigh" pos="0 -0.09 0">
        <joint name="right_hip" class="leg"/>
        <inertial pos="0 0 -0.1685" mass="5.025" diaginertia="0.0664 0.0664 0.00664"/>
        <geom name="right_thigh" class="visual" size="0.05" fromto="0 0 0 0 0 -0.392" rgba="0.85 0.45 0.35 1"/>
        <body name="right_shin" pos="0 0 -0.392">
          <joint name="right_knee" class="leg"/>
          <inertial pos="0 0 -0.1685" mass="2.188" diaginertia="0.0276 0.0276 0.00276"/>
          <geom name="right_shin" class="visual" size="0.04" fromto="0 0 0 0 0 -0.392" rgba="0.85 0.45 0.35 1"/>
          <body name="right_foot" pos="0 0 -0.392">
            <joint name="right_ankle" class="leg"/>
            <inertial pos="0.0135 0 -0.03212" mass="0.678" diaginertia="0.00175 0.00175 0.000175"/>
            <geom name="right_foot" class="visual" type="box" size="0.1035 0.04 0.025" pos="0.0315 0 -0.03925"
                  rgba="0.85 0.45 0.35 1"/>
            <geom name="right_heel" class="collision" pos="-0.072 0 -0.06375"/>
            <geom name="right_toe" class="collision" pos="0.135 0 -0.06375"/>
            <site name="right_ankle" pos="0 0 0"/>
            <site name="right_heel" pos="-0.072 0 -0.06425"/>
            <site name="right_toe" pos="0.135 0 -0.06425"/>
          </body>
        </body>
      </body>
      <!-- shoulder 0.29 m above the hip on the trunk axis (a choice [C]; Table 1 is silent) -->
      <body name="left_arm" pos="0 0.2 0.29">
        <joint name="left_shoulder" class="arm"/>
        <inertial pos="0 0 -0.2418" mass="2.15" diaginertia="0.0578 0.0578 0.00578"/>
        <geom name="left_arm" class="visual" size="0.035" fromto="0 0 0 0 0 -0.586" rgba="0.35 0.55 0.85 1"/>
        <site name="left_hand" pos="0 0 -0.586"/>
      </body>
      <body name="right_arm" pos="0 -0.2 0.29">
        <joint name="right_shoulder" class="arm"/>
        <inertial pos="0 0 -0.2418" mass="2.15" diaginertia="0.0578 0.0578 0.00578"/>
        <geom name="right_arm" class="visual" size="0.035" fromto="0 0 0 0 0 -0.586" rgba="0.85 0.45 0.35 1"/>
        <site name="right_hand" pos="0 0 -0.586"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="left_hip" joint="left_hip" class="leg"/>
    <motor name="left_knee" joint="left_knee" class="leg"/>
    <motor name="left_ankle" joint="left_ankle" class="leg"/>
    <motor name="right_hip" joint="right_hip" class="leg"/>
    <motor name="right_knee" joint="right_knee" class="leg"/>
    <motor name="right_ankle" joint="right_ankle" class="leg"/>
    <motor name="left_shoulder" joint="left_shoulder" class="arm"/>
    <motor name="right_shoulder" joint="right_shoulder" class="arm"/>
  </actuator>

  <sensor>
    <contact name="left_foot_contact" body1="left_foot" data="found force torque pos" reduce="netforce"/>
    <contact name="right_foot_contact" body1="right_foot" data="found force torque pos" reduce="netforce"/>
    <subtreecom name="com" body="trunk"/>
  </sensor>

  <keyframe>
    <key name="home" qpos="0 0 0 0 0 0 0 0 0 0 0"/>
  </keyframe>
</mujoco>
