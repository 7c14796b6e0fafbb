<!-- A whole-body test model for rectipose.io.mjcf: branching, fixed bodies, rotated frames,
     defaults, classes and childclass, anchored joints, ref, slides, a ball and a free joint. -->
<mujoco model="test_humanoid">
  <compiler angle="degree"/>
  <default>
    <joint limited="true" damping="1"/>
    <geom type="capsule" size="0.03 0.1"/>
    <default class="hip">
      <joint axis="1 0 0" range="-60 100"/>
    </default>
    <default class="knee">
      <joint axis="0 1 0" range="-150 0" pos="0 0 0.02"/>
    </default>
    <default class="arm">
      <joint range="-90 90" armature="0.01"/>
      <geom size="0.025 0.12"/>
    </default>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="5 5 0.1"/>
    <body name="pelvis" pos="0 0 1" euler="0 0 15">
      <freejoint name="root"/>
      <geom type="sphere" size="0.1"/>
      <body name="torso" pos="0 0 0.2">
        <joint name="abdomen_z" axis="0 0 1" range="-45 45" pos="0 0 -0.05"/>
        <joint name="abdomen_y" axis="0 1 0" range="-75 30" pos="0 0 -0.05"/>
        <joint name="abdomen_x" axis="1 0 0" range="-35 35" pos="0 0.01 -0.05" ref="10"/>
        <geom fromto="0 0 0 0 0 0.2"/>
        <body name="chest" pos="0 0 0.25" quat="0.99 0.05 0.1 0">
          <body name="head" pos="0 0 0.2">
            <joint name="neck" type="ball" limited="false"/>
            <geom type="sphere" size="0.09"/>
          </body>
          <frame pos="0 -0.2 0" euler="10 0 0">
            <body name="upper_arm_r" childclass="arm" axisangle="1 0 0 30">
              <joint name="shoulder_r1" axis="2 1 1"/>
              <joint name="shoulder_r2" axis="0 -1 1" ref="-20"/>
              <geom fromto="0 0 0 0.18 -0.18 -0.18"/>
              <body name="lower_arm_r" pos="0.18 -0.18 -0.18">
                <joint name="elbow_r" axis="0 -1 1" range="-90 50"/>
                <geom fromto="0 0 0 0.18 0.18 0.18"/>
                <body name="hand_r" pos="0.18 0.18 0.18" xyaxes="0 1 0 -1 0 0"/>
              </body>
            </body>
          </frame>
          <body name="upper_arm_l" pos="0 0.2 0" childclass="arm" axisangle="1 0 0 -30">
            <joint name="shoulder_l1" axis="2 -1 1"/>
            <joint name="shoulder_l2" axis="0 1 1"/>
            <geom fromto="0 0 0 0.18 0.18 -0.18"/>
            <body name="lower_arm_l" pos="0.18 0.18 -0.18">
              <joint name="elbow_l" axis="0 1 1" range="-90 50"/>
              <joint name="wrist_l_slide" type="slide" axis="1 1 0" range="-0.02 0.02" ref="0.005"/>
              <geom fromto="0 0 0 0.18 -0.18 0.18"/>
              <body name="hand_l" pos="0.18 -0.18 0.18"/>
            </body>
          </body>
        </body>
      </body>
      <body name="thigh_r" pos="0 -0.1 -0.04" zaxis="0 0.2 1">
        <joint name="hip_r_x" class="hip"/>
        <joint name="hip_r_z" axis="0 0 1" range="-60 35"/>
        <geom fromto="0 0 0 0 0 -0.4"/>
        <joint name="hip_r_y" axis="0 1 0" range="-110 20"/>
        <body name="shin_r" pos="0 0.01 -0.403" childclass="knee">
          <geom fromto="0 0 0 0 0 -0.45"/>
          <joint name="knee_r"/>
          <body name="foot_r" pos="0 0 -0.45">
            <joint name="ankle_r_slide" type="slide" axis="0 0 1" range="-0.01 0.01"/>
            <geom type="box" size="0.1 0.05 0.03"/>
            <joint name="ankle_r" axis="0 1 0" range="-50 50" pos="0 0 0.08"/>
          </body>
        </body>
      </body>
      <body name="thigh_l" pos="0 0.1 -0.04">
        <joint name="hip_l_x" class="hip"/>
        <joint name="hip_l_z" axis="0 0 -1" range="-60 35"/>
        <geom fromto="0 0 0 0 0 -0.4"/>
        <joint name="hip_l_y" axis="0 1 0" range="-110 20" pos="0 0 0.01"/>
        <body name="shin_l" pos="0 -0.01 -0.403">
          <geom fromto="0 0 0 0 0 -0.45"/>
          <joint name="knee_l" class="knee"/>
          <body name="foot_l" pos="0 0 -0.45">
            <geom type="box" size="0.1 0.05 0.03"/>
            <joint name="ankle_l" axis="0 1 0" range="-50 50" pos="0 0 0.08"/>
            <joint name="toe_l_slide" type="slide" axis="1 0 0" range="-0.01 0.01"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
