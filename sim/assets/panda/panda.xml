<!-- Franka Emika Panda (7-DOF) with its parallel gripper, for the LabEvolver bench.
     Kinematics, inertias and meshes: see LICENSE in this folder (Apache-2.0).
     Gains follow MuJoCo Menagerie's Panda; joint speed limits are Franka's published ones
     (2.175 rad/s for joints 1-4, 2.61 rad/s for joints 5-7) and live in sim/robot.py. -->
<mujoco model="panda">
  <compiler angle="radian" meshdir="."/>

  <asset>
    <material name="panda_white" rgba="0.94 0.94 0.93 1" specular="0.3" shininess="0.4"/>
    <material name="panda_black" rgba="0.12 0.12 0.13 1" specular="0.3" shininess="0.4"/>
    <mesh name="link0_viz" file="visual/link0.stl"/>
    <mesh name="link1_viz" file="visual/link1.stl"/>
    <mesh name="link2_viz" file="visual/link2.stl"/>
    <mesh name="link3_viz" file="visual/link3.stl"/>
    <mesh name="link4_viz" file="visual/link4.stl"/>
    <mesh name="link5_viz" file="visual/link5.stl"/>
    <mesh name="link6_viz" file="visual/link6.stl"/>
    <mesh name="link7_viz" file="visual/link7.stl"/>
    <mesh name="hand_viz" file="visual/hand.stl"/>
    <mesh name="finger_viz" file="visual/finger.stl" scale="1.75 1.0 1.4"/>
    <mesh name="link0_col" file="collision/link0.stl"/>
    <mesh name="link1_col" file="collision/link1.stl"/>
    <mesh name="link2_col" file="collision/link2.stl"/>
    <mesh name="link3_col" file="collision/link3.stl"/>
    <mesh name="link4_col" file="collision/link4.stl"/>
    <mesh name="link5_col" file="collision/link5.stl"/>
    <mesh name="link6_col" file="collision/link6.stl"/>
    <mesh name="link7_col" file="collision/link7.stl"/>
    <mesh name="hand_col" file="collision/hand.stl"/>
  </asset>

  <default>
    <default class="panda">
      <joint axis="0 0 1" limited="true" armature="0.1" damping="1"/>
      <!-- Arm geoms collide with labware (bit 4), bench surfaces (bit 2) and stations (bit 8)
           so that the lab can report a collision; the arm never collides with itself. -->
      <default class="viz">
        <geom type="mesh" contype="0" conaffinity="0" group="2" mass="0" material="panda_white"/>
      </default>
      <default class="col">
        <geom type="mesh" contype="8" conaffinity="6" group="3" rgba="0.5 0.6 0.7 1"/>
      </default>
      <default class="finger">
        <joint type="slide" axis="0 1 0" range="0 0.04" damping="20" armature="0.05"/>
      </default>
      <!-- Fingertip pads (after MuJoCo Menagerie's Panda): what holds labware, by friction.
           The inner face of each pad lies in its finger's sliding plane (y = 0 of the finger),
           so the opening between the pads is the sum of the two finger joints. One pad a
           finger, 16 x 34 mm, from 8 mm above the tcp to 26 mm below it: multiccd gives contacts
           spread along it, and with condim 4 (torsional friction) they hold a vessel against
           turning about the pinch axis, the axis a pour tilts it about. Three stacked pads held
           the same (docs/simulator.md, the grasp sweep) at twice the step time. The contact is
           stiff and overdamped (solref in stiffness / damping): a held object drifted along the
           pads by up to 2.4 mm in a fast 90 degree tilt with the default 8 ms time constant,
           0.8 mm with these. -->
      <default class="pad">
        <geom type="box" size="0.008 0.002 0.017" contype="8" conaffinity="6" group="3" condim="4" friction="1 0.005 0.0001" solref="-250000 -8000" solimp="0.95 0.99 0.001" priority="1" mass="0" rgba="0.2 0.2 0.2 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="link0" childclass="panda">
      <geom class="viz" mesh="link0_viz"/>
      <geom class="col" mesh="link0_col" mass="2.91242"/>
      <body name="link1" pos="0 0 0.333">
        <joint name="joint1" range="-2.8973 2.8973"/>
        <geom class="viz" mesh="link1_viz"/>
        <geom class="col" mesh="link1_col" mass="2.7063"/>
        <body name="link2" quat="0.707107 -0.707107 0 0">
          <joint name="joint2" range="-1.7628 1.7628"/>
          <geom class="viz" mesh="link2_viz"/>
          <geom class="col" mesh="link2_col" mass="2.73046"/>
          <body name="link3" pos="0 -0.316 0" quat="0.707107 0.707107 0 0">
            <joint name="joint3" range="-2.8973 2.8973"/>
            <geom class="viz" mesh="link3_viz"/>
            <geom class="col" mesh="link3_col" mass="2.04104"/>
            <body name="link4" pos="0.0825 0 0" quat="0.707107 0.707107 0 0">
              <joint name="joint4" range="-3.0718 -0.4"/>
              <geom class="viz" mesh="link4_viz"/>
              <geom class="col" mesh="link4_col" mass="2.08129"/>
              <body name="link5" pos="-0.0825 0.384 0" quat="0.707107 -0.707107 0 0">
                <joint name="joint5" range="-2.8973 2.8973"/>
                <geom class="viz" mesh="link5_viz"/>
                <geom class="col" mesh="link5_col" mass="3.00049"/>
                <body name="link6" euler="1.5707963 0 1.5707963">
                  <joint name="joint6" range="-1.6573 2.1127"/>
                  <geom class="viz" mesh="link6_viz"/>
                  <geom class="col" mesh="link6_col" mass="1.3235"/>
                  <body name="link7" pos="0.088 0 0" euler="1.5707963 0 0.7853982">
                    <joint name="joint7" range="-2.8973 2.8973"/>
                    <geom class="viz" mesh="link7_viz" material="panda_black"/>
                    <geom class="col" mesh="link7_col" mass="0.2"/>
                    <!-- The hand: the weld that carries grasped labware attaches to this body. -->
                    <body name="gripper" pos="0 0 0.107" quat="0.92388 0 0 -0.382683">
                      <geom class="viz" mesh="hand_viz"/>
                      <geom class="col" mesh="hand_col" mass="0.81909"/>
                      <site name="tcp" pos="0 0 0.1034" size="0.004" group="4"/>
                      <body name="finger_left" pos="0 0 0.0584">
                        <inertial pos="0 0.0119 0.0434" mass="0.0927" diaginertia="6.6e-05 6.1e-05 1.1e-05"/>
                        <joint name="finger_left_joint" class="finger"/>
                        <geom class="viz" mesh="finger_viz" material="panda_black"/>
                        <!-- The finger's outer part: a collision, not a grip (bad poses hit it). -->
                        <geom name="finger_left_col" type="box" size="0.015 0.006 0.025" pos="0 0.012 0.05" contype="8" conaffinity="6" group="3" mass="0"/>
                        <geom name="finger_left_pad" class="pad" pos="0 0.002 0.054"/>
                      </body>
                      <body name="finger_right" pos="0 0 0.0584" quat="0 0 0 1">
                        <inertial pos="0 0.0119 0.0434" mass="0.0927" diaginertia="6.6e-05 6.1e-05 1.1e-05"/>
                        <joint name="finger_right_joint" class="finger"/>
                        <geom class="viz" mesh="finger_viz" material="panda_black"/>
                        <!-- The finger's outer part: a collision, not a grip (bad poses hit it). -->
                        <geom name="finger_right_col" type="box" size="0.015 0.006 0.025" pos="0 0.012 0.05" contype="8" conaffinity="6" group="3" mass="0"/>
                        <geom name="finger_right_pad" class="pad" pos="0 0.002 0.054"/>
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

  <tendon>
    <fixed name="split">
      <joint joint="finger_left_joint" coef="0.5"/>
      <joint joint="finger_right_joint" coef="0.5"/>
    </fixed>
  </tendon>

  <!-- The fingers mimic each other (a rack and pinion in the real hand). -->
  <equality>
    <joint name="finger_coupling" joint1="finger_left_joint" joint2="finger_right_joint" solimp="0.95 0.99 0.001" solref="0.005 1"/>
  </equality>

  <actuator>
    <position name="joint1" joint="joint1" kp="4500" kv="450" forcerange="-87 87" ctrlrange="-2.8973 2.8973"/>
    <position name="joint2" joint="joint2" kp="4500" kv="450" forcerange="-87 87" ctrlrange="-1.7628 1.7628"/>
    <position name="joint3" joint="joint3" kp="3500" kv="350" forcerange="-87 87" ctrlrange="-2.8973 2.8973"/>
    <position name="joint4" joint="joint4" kp="3500" kv="350" forcerange="-87 87" ctrlrange="-3.0718 -0.4"/>
    <position name="joint5" joint="joint5" kp="2000" kv="200" forcerange="-12 12" ctrlrange="-2.8973 2.8973"/>
    <position name="joint6" joint="joint6" kp="2000" kv="200" forcerange="-12 12" ctrlrange="-1.6573 2.1127"/>
    <position name="joint7" joint="joint7" kp="2000" kv="200" forcerange="-12 12" ctrlrange="-2.8973 2.8973"/>
    <!-- One servo for both fingers, on the tendon that averages them (Menagerie's "split"): its
         set-point is each finger's distance from the centre, m. Closing on an object, the lab
         sets it inside the object by force / stiffness (sim/grasp.py), so the pads squeeze
         with that force: a set-point below 0 is how the servo squeezes a thin tube. -->
    <position name="gripper" tendon="split" kp="2000" kv="100" ctrlrange="-0.06 0.04" forcerange="-140 140"/>
  </actuator>
</mujoco>
