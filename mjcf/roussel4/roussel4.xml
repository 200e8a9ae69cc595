<!-- roussel4: planar 4-DOF biped of Roussel, Canudas-de-Wit & Goswami (1998). The paper gives no
     physical parameters: this model takes Winter's anthropometry for a 75 kg, 1.75 m person
     (choices [C], README.md "Parameters"). The trunk is a point mass at the hip held upright
     (no rooty), feet are massless points; with the stance tip held (pinned ankle) the model has 4 DOF.
     Frames: x forward, z up, hinges about +y. -->
<mujoco model="roussel4">
  <compiler angle="radian" autolimits="true" inertiafromgeom="false"/>

  <option timestep="0.001" integrator="implicitfast" cone="elliptic"/>

  <default>
    <default class="roussel4">
      <site group="4" size="0.008" rgba="1 0.3 0.1 1"/>
      <default class="visual">
        <geom type="capsule" contype="0" conaffinity="0" group="2" density="0"/>
      </default>
      <default class="collision">
        <!-- massless point foot: sphere of radius 5 mm whose bottom is at the shank length -->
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
    </default>
  </default>

  <worldbody>
    <!-- standing pose at qpos0: hip at 0.4288 + 0.4305 = 0.8593 m, foot bottoms at z = 0 -->
    <body name="trunk" pos="0 0 0.8593" childclass="roussel4">
      <joint name="rootx" class="free" type="slide" axis="1 0 0"/>
      <joint name="rootz" class="free" type="slide" axis="0 0 1"/>
      <!-- trunk: point mass 50.85 kg at the hip, held upright (no rotational DOF);
           its inertia never enters the dynamics and is set to 1e-6 only because MuJoCo
           requires a moving body to have one -->
      <inertial pos="0 0 0" mass="50.85" diaginertia="1e-6 1e-6 1e-6"/>
      <geom name="trunk" class="visual" type="sphere" size="0.1" rgba="0.55 0.6 0.75 1"/>
      <site name="hip" pos="0 0 0"/>
      <body name="left_thigh" pos="0 0.1 0">
        <joint name="left_hip" class="leg"/>
        <inertial pos="0 0 -0.1856" mass="7.5" diaginertia="0.1438 0.1438 0.01438"/>
        <geom name="left_thigh" class="visual" size="0.06" fromto="0 0 0 0 0 -0.4288" rgba="0.35 0.55 0.85 1"/>
        <body name="left_shin" pos="0 0 -0.4288">
          <joint name="left_knee" class="leg"/>
          <inertial pos="0 0 -0.1864" mass="3.4875" diaginertia="0.0589 0.0589 0.00589"/>
          <geom name="left_shin" class="visual" size="0.045" fromto="0 0 0 0 0 -0.4255" rgba="0.35 0.55 0.85 1"/>
          <geom name="left_tip" class="collision" pos="0 0 -0.4255"/>
          <site name="left_tip" pos="0 0 -0.4305"/>
        </body>
      </body>
      <body name="right_thigh" pos="0 -0.1 0">
        <joint name="right_hip" class="leg"/>
        <inertial pos="0 0 -0.1856" mass="7.5" diaginertia="0.1438 0.1438 0.01438"/>
        <geom name="right_thigh" class="visual" size="0.06" fromto="0 0 0 0 0 -0.4288" rgba="0.85 0.45 0.35 1"/>
        <body name="right_shin" pos="0 0 -0.4288">
          <joint name="right_knee" class="leg"/>
          <inertial pos="0 0 -0.1864" mass="3.4875" diaginertia="0.0589 0.0589 0.00589"/>
          <geom name="right_shin" class="visual" size="0.045" fromto="0 0 0 0 0 -0.4255" rgba="0.85 0.45 0.35 1"/>
          <geom name="right_tip" class="collision" pos="0 0 -0.4255"/>
          <site name="right_tip" pos="0 0 -0.4305"/>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="left_hip" joint="left_hip" class="leg"/>
    <motor name="left_knee" joint="left_knee" class="leg"/>
    <motor name="right_hip" joint="right_hip" class="leg"/>
    <motor name="right_knee" joint="right_knee" class="leg"/>
  </actuator>

  <sensor>
    <contact name="left_foot_contact" geom1="left_tip" data="found force torque pos" reduce="netforce"/>
    <contact name="right_foot_contact" geom1="right_tip" data="found force torque pos" reduce="netforce"/>
    <subtreecom name="com" body="trunk"/>
  </sensor>

  <keyframe>
    <!-- gait boundary pose: straight legs, tips a step S = 0.6 m apart (left leg in front),
         each leg asin(0.3/0.8593) = 20.43 deg from vertical, hip at 0.8052 m -->
    <key name="home" qpos="0 -0.054069293928752 -0.356633320199539 0 0.356633320199539 0"/>
  </keyframe>
</mujoco>
