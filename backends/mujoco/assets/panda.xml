<!--
  Franka Emika Panda arm with hand, built from primitives so that it needs no mesh files.

  Kinematics (link offsets, joint axes, joint limits) follow Franka's published
  parameters, the same values as franka_description and MuJoCo Menagerie's panda.xml.
  Masses and centres of mass follow Franka's identified dynamics (as in Menagerie), with
  the inertia tensors reduced to their diagonals. Arm links carry visual capsules only:
  like most manipulation benchmarks we do not model self-collision or arm-object contact,
  only the hand, the fingers and what they hold touch the scene. Bodies have gravcomp="1"
  because the real Panda's controller compensates gravity itself.

  The backend adds the task objects, the actuated tool-centre-point site "tcp" is at the
  centre of the finger pads, 0.1034 m along the hand's z axis (Franka's standard TCP).
-->
<mujoco model="panda">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.00208333333333333333" integrator="implicitfast" cone="elliptic" impratio="10"/>
  <default>
    <default class="panda">
      <joint armature="0.1" damping="1"/>
      <geom type="capsule" contype="0" conaffinity="0" group="1" rgba="0.92 0.92 0.95 1" density="0"/>
      <default class="arm_big">
        <general biastype="affine" gainprm="4500" biasprm="0 -4500 -450" forcerange="-87 87"/>
      </default>
      <default class="arm_mid">
        <general biastype="affine" gainprm="3500" biasprm="0 -3500 -350" forcerange="-87 87"/>
      </default>
      <default class="arm_small">
        <general biastype="affine" gainprm="2000" biasprm="0 -2000 -200" forcerange="-12 12"/>
      </default>
      <default class="finger">
        <joint type="slide" range="0 0.04" armature="0.01" damping="10"/>
        <geom type="box" contype="1" conaffinity="1" group="0" density="0" friction="1.5 0.01 0.001" condim="4" rgba="0.3 0.3 0.3 1"/>
        <position kp="300" kv="20" ctrlrange="0 0.04" forcerange="-40 40"/>
      </default>
    </default>
  </default>
  <worldbody>
    <body name="link0" childclass="panda">
      <inertial mass="0.629769" pos="-0.041018 -0.00014 0.049974" diaginertia="0.00315 0.00388 0.004285"/>
      <geom fromto="0 0 0 0 0 0.14" size="0.06" rgba="0.25 0.25 0.25 1"/>
      <body name="link1" pos="0 0 0.333" gravcomp="1">
        <inertial mass="4.970684" pos="0.003875 0.002081 -0.04762" diaginertia="0.70337 0.70661 0.009117"/>
        <joint name="joint1" axis="0 0 1" range="-2.8973 2.8973"/>
        <geom fromto="0 0 -0.19 0 0 0" size="0.06"/>
        <body name="link2" quat="1 -1 0 0" gravcomp="1">
          <inertial mass="0.646926" pos="-0.003141 -0.02872 0.003495" diaginertia="0.007962 0.02811 0.025995"/>
          <joint name="joint2" axis="0 0 1" range="-1.7628 1.7628"/>
          <geom fromto="0 0 0 0 -0.2 0" size="0.06"/>
          <body name="link3" pos="0 -0.316 0" quat="1 1 0 0" gravcomp="1">
            <inertial mass="3.228604" pos="0.027518 0.039252 -0.066502" diaginertia="0.037242 0.036155 0.01083"/>
            <joint name="joint3" axis="0 0 1" range="-2.8973 2.8973"/>
            <geom fromto="0 0 -0.12 0 0 0" size="0.055"/>
            <body name="link4" pos="0.0825 0 0" quat="1 1 0 0" gravcomp="1">
              <inertial mass="3.587895" pos="-0.05317 0.104419 0.027454" diaginertia="0.025853 0.019552 0.028323"/>
              <joint name="joint4" axis="0 0 1" range="-3.0718 -0.0698"/>
              <geom fromto="0 0 0 -0.0825 0.1 0" size="0.055"/>
              <body name="link5" pos="-0.0825 0.384 0" quat="1 -1 0 0" gravcomp="1">
                <inertial mass="1.225946" pos="-0.011953 0.041065 -0.038437" diaginertia="0.035549 0.029474 0.008627"/>
                <joint name="joint5" axis="0 0 1" range="-2.8973 2.8973"/>
                <geom fromto="0 0 -0.26 0 0 0" size="0.05"/>
                <body name="link6" quat="1 1 0 0" gravcomp="1">
                  <inertial mass="1.666555" pos="0.060149 -0.014117 -0.010517" diaginertia="0.001964 0.004354 0.005433"/>
                  <joint name="joint6" axis="0 0 1" range="-0.0175 3.7525"/>
                  <geom fromto="0 0 0 0.088 0 0" size="0.05"/>
                  <body name="link7" pos="0.088 0 0" quat="1 1 0 0" gravcomp="1">
                    <inertial mass="0.735522" pos="0.010517 -0.004252 0.061597" diaginertia="0.012516 0.010027 0.004815"/>
                    <joint name="joint7" axis="0 0 1" range="-2.8973 2.8973"/>
                    <geom fromto="0 0 0 0 0 0.1" size="0.04"/>
                    <body name="hand" pos="0 0 0.107" quat="0.9238795 0 0 -0.3826834" gravcomp="1">
                      <inertial mass="0.73" pos="-0.01 0 0.03" diaginertia="0.001 0.0025 0.0017"/>
                      <geom name="hand_palm" type="box" size="0.03 0.1 0.03" pos="0 0 0.03" contype="1" conaffinity="1" group="0" rgba="0.92 0.92 0.95 1"/>
                      <site name="tcp" pos="0 0 0.1034" size="0.005" rgba="1 0 0 1" group="2"/>
                      <body name="left_finger" pos="0 0 0.0584" gravcomp="1">
                        <inertial mass="0.015" pos="0 0.01 0.03" diaginertia="2.4e-6 2.4e-6 1e-6"/>
                        <joint name="finger_joint1" class="finger" axis="0 1 0"/>
                        <geom name="left_finger_pad" class="finger" size="0.01 0.006 0.017" pos="0 0.006 0.037"/>
                      </body>
                      <body name="right_finger" pos="0 0 0.0584" quat="0 0 0 1" gravcomp="1">
                        <inertial mass="0.015" pos="0 0.01 0.03" diaginertia="2.4e-6 2.4e-6 1e-6"/>
                        <joint name="finger_joint2" class="finger" axis="0 1 0"/>
                        <geom name="right_finger_pad" class="finger" size="0.01 0.006 0.017" pos="0 0.006 0.037"/>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <general name="actuator1" joint="joint1" class="arm_big" ctrlrange="-2.8973 2.8973"/>
    <general name="actuator2" joint="joint2" class="arm_big" ctrlrange="-1.7628 1.7628"/>
    <general name="actuator3" joint="joint3" class="arm_mid" ctrlrange="-2.8973 2.8973"/>
    <general name="actuator4" joint="joint4" class="arm_mid" ctrlrange="-3.0718 -0.0698"/>
    <general name="actuator5" joint="joint5" class="arm_small" ctrlrange="-2.8973 2.8973"/>
    <general name="actuator6" joint="joint6" class="arm_small" ctrlrange="-0.0175 3.7525"/>
    <general name="actuator7" joint="joint7" class="arm_small" ctrlrange="-2.8973 2.8973"/>
    <position name="finger_actuator1" joint="finger_joint1" class="finger"/>
    <position name="finger_actuator2" joint="finger_joint2" class="finger"/>
  </actuator>
</mujoco>
