<!-- arm4: a small MJCF arm written for gravsym's tests (no license restriction: part of
     gravsym). It exercises what MuJoCo's compiler resolves and gravsym must read from the
     compiled model: <default> classes, angles in degrees, euler/axisangle/xyaxes frames,
     inertia from geoms (capsule, box, sphere; no <inertial>), an explicit full inertia,
     a hinge whose anchor is off the body origin, two hinges in one body, a slide joint,
     a body welded without a joint, a branch (two fingers) coupled by an <equality joint>. -->
<mujoco model="arm4">
  <compiler angle="degree" inertiafromgeom="auto"/>
  <option gravity="0 0 -9.81"/>
  <default>
    <joint damping="0.1" limited="true"/>
    <geom density="1000"/>
    <default class="link">
      <geom type="capsule" size="0.03"/>
    </default>
  </default>
  <worldbody>
    <body name="base" pos="0 0 0.1">
      <geom type="cylinder" size="0.06 0.05"/>
      <body name="shoulder" pos="0 0 0.08" euler="0 0 30">
        <joint name="j1" type="hinge" axis="0 0 1" range="-170 170"/>
        <geom class="link" fromto="0 0 0 0 0 0.12"/>
        <body name="upper" pos="0 0 0.15" xyaxes="0 1 0 -1 0 0">
          <joint name="j2" type="hinge" axis="0 1 0" pos="0.01 0 -0.02" range="-120 120"/>
          <geom class="link" fromto="0 0 0 0.3 0 0"/>
          <geom type="sphere" size="0.04" pos="0.3 0 0"/>
          <body name="fore" pos="0.3 0 0" axisangle="1 0 0 45">
            <joint name="j3" type="hinge" axis="0 1 0" range="-150 150"/>
            <joint name="j4" type="hinge" axis="1 0 0" pos="0.05 0 0" limited="false"/>
            <inertial pos="0.12 0.01 0" mass="0.8" fullinertia="0.002 0.01 0.011 0.0001 -0.0002 0.00005"/>
            <body name="camera" pos="0.1 0 0.04" euler="10 20 0">
              <geom type="box" size="0.02 0.03 0.01"/>
            </body>
            <body name="hand" pos="0.25 0 0">
              <geom type="box" size="0.03 0.04 0.02"/>
              <body name="finger_l" pos="0.03 0.02 0">
                <joint name="fl" type="slide" axis="0 1 0" range="0 0.04"/>
                <geom type="box" size="0.02 0.005 0.01" pos="0.02 0 0"/>
              </body>
              <body name="finger_r" pos="0.03 -0.02 0">
                <joint name="fr" type="slide" axis="0 -1 0" range="0 0.04"/>
                <geom type="box" size="0.02 0.005 0.01" pos="0.02 0 0"/>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <equality>
    <joint joint1="fr" joint2="fl" polycoef="0 1 0 0 0"/>
  </equality>
</mujoco>
