<mujoco model="delta_3rrpar_ideal">
  <compiler angle="radian" autolimits="true"/>

  <option timestep="0.001" integrator="RK4" gravity="0 0 -9.8"/>

  <default>
    <default class="delta_3rrpar">
      <geom contype="0" conaffinity="0" group="2"/>
      <site group="4" size="0.003"/>
      <equality solref="0.002 1" solimp="0.9999 0.9999 0.001 0.5 2"/>
      <default class="actuated">
        <joint type="hinge" axis="0 -1 0" damping="0" frictionloss="0" armature="0"/>
      </default>
      <default class="rod_joint">
        <joint type="hinge"/>
      </default>
      <default class="base">
        <geom type="cylinder" rgba="0.35 0.35 0.4 1"/>
      </default>
      <default class="upper_link">
        <geom type="capsule" size="0.008" rgba="0.85 0.45 0.1 1"/>
      </default>
      <default class="elbow">
        <geom type="cylinder" size="0.006" rgba="0.5 0.5 0.5 1"/>
      </default>
      <default class="rod">
        <geom type="capsule" size="0.004" rgba="0.7 0.7 0.75 1"/>
      </default>
      <default class="platform">
        <geom type="cylinder" rgba="0.2 0.45 0.8 1"/>
      </default>
      <default class="joint_site">
        <site type="sphere"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="base" childclass="delta_3rrpar">
      <geom name="base" class="base" size="0.18 0.01" pos="0 0 0.012"/>
      <body name="upper_1" pos="0.16 0 0" quat="0.887428707241 0 0.460944996247 0">
        <joint name="q11" class="actuated" ref="-0.958119548864"/>
        <inertial pos="0.1 0 0" mass="0.3" diaginertia="9.6e-06 0.001 0.001"/>
        <geom name="upper_1" class="upper_link" fromto="0 0 0 0.2 0 0"/>
        <geom class="elbow" fromto="0.2 -0.025 0 0.2 0.025 0"/>
        <body name="rod_1a" pos="0.2 -0.025 0" quat="0.999364420297 0 -0.0356476569272 0">
          <joint name="rod_1a_swing" class="rod_joint" axis="0 1 0" ref="-0.0713104223137"/>
          <joint name="rod_1a_tilt" class="rod_joint" axis="1 0 0" ref="0"/>
          <inertial pos="0 0 -0.1" mass="0.1" diaginertia="0.001 0.001 1e-10"/>
          <geom name="rod_1a" class="rod" fromto="0 0 0 0 0 -0.2"/>
          <site name="rod_1a_end" class="joint_site" pos="0 0 -0.2"/>
        </body>
        <body name="rod_1b" pos="0.2 0.025 0" quat="0.999364420297 0 -0.0356476569272 0">
          <joint name="rod_1b_swing" class="rod_joint" axis="0 1 0" ref="-0.0713104223137"/>
          <joint name="rod_1b_tilt" class="rod_joint" axis="1 0 0" ref="0"/>
          <inertial pos="0 0 -0.1" mass="0.1" diaginertia="0.001 0.001 1e-10"/>
          <geom name="rod_1b" class="rod" fromto="0 0 0 0 0 -0.2"/>
          <site name="rod_1b_end" class="joint_site" pos="0 0 -0.2"/>
        </body>
      </body>
      <body name="upper_2" pos="0 0.16 0" quat="0.627506856709 -0.3259373326 0.3259373326 0.627506856709">
        <joint name="q12" class="actuated" ref="-0.958119548864"/>
        <inertial pos="0.1 0 0" mass="0.3" diaginertia="9.6e-06 0.001 0.001"/>
        <geom name="upper_2" class="upper_link" fromto="0 0 0 0.2 0 0"/>
        <geom class="elbow" fromto="0.2 -0.025 0 0.2 0.025 0"/>
        <body name="rod_2a" pos="0.2 -0.025 0" quat="0.999364420297 0 -0.0356476569272 0">
          <joint name="rod_2a_swing" class="rod_joint" axis="0 1 0" ref="-0.0713104223137"/>
          <joint name="rod_2a_tilt" class="rod_joint" axis="1 0 0" ref="0"/>
          <inertial pos="0 0 -0.1" mass="0.1" diaginertia="0.001 0.001 1e-10"/>
          <geom name="rod_2a" class="rod" fromto="0 0 0 0 0 -0.2"/>
          <site name="rod_2a_end" class="joint_site" pos="0 0 -0.2"/>
        </body>
        <body name="rod_2b" pos="0.2 0.025 0" quat="0.999364420297 0 -0.0356476569272 0">
          <joint name="rod_2b_swing" class="rod_joint" axis="0 1 0" ref="-0.0713104223137"/>
          <joint name="rod_2b_tilt" class="rod_joint" axis="1 0 0" ref="0"/>
          <inertial pos="0 0 -0.1" mass="0.1" diaginertia="0.001 0.001 1e-10"/>
          <geom name="rod_2b" class="rod" fromto="0 0 0 0 0 -0.2"/>
          <site name="rod_2b_end" class="joint_site" pos="0 0 -0.2"/>
        </body>
      </body>
      <body name="upper_3" pos="-0.16 0 0" quat="0 -0.460944996247 0 0.887428707241">
        <joint name="q13" class="actuated" ref="-0.958119548864"/>
        <inertial pos="0.1 0 0" mass="0.3" diaginertia="9.6e-06 0.001 0.001"/>
        <geom name="upper_3" class="upper_link" fromto="0 0 0 0.2 0 0"/>
        <geom class="elbow" fromto="0.2 -0.025 0 0.2 0.025 0"/>
        <body name="rod_3a" pos="0.2 -0.025 0" quat="0.999364420297 0 -0.0356476569272 0">
          <joint name="rod_3a_swing" class="rod_joint" axis="0 1 0" ref="-0.0713104223137"/>
          <joint name="rod_3a_tilt" class="rod_joint" axis="1 0 0" ref="0"/>
          <inertial pos="0 0 -0.1" mass="0.1" diaginertia="0.001 0.001 1e-10"/>
          <geom name="rod_3a" class="rod" fromto="0 0 0 0 0 -0.2"/>
          <site name="rod_3a_end" class="joint_site" pos="0 0 -0.2"/>
        </body>
        <body name="rod_3b" pos="0.2 0.025 0" quat="0.999364420297 0 -0.0356476569272 0">
          <joint name="rod_3b_swing" class="rod_joint" axis="0 1 0" ref="-0.0713104223137"/>
          <joint name="rod_3b_tilt" class="rod_joint" axis="1 0 0" ref="0"/>
          <inertial pos="0 0 -0.1" mass="0.1" diaginertia="0.001 0.001 1e-10"/>
          <geom name="rod_3b" class="rod" fromto="0 0 0 0 0 -0.2"/>
          <site name="rod_3b_end" class="joint_site" pos="0 0 -0.2"/>
        </body>
      </body>
    </body>
    <body name="platform" childclass="delta_3rrpar" pos="0 0 -0.29">
      <freejoint name="platform"/>
      <inertial pos="0 0 0" mass="0.4" diaginertia="0.00144 0.00144 0.00288"/>
      <geom name="platform" class="platform" size="0.12 0.006"/>
      <site name="platform_center" class="joint_site"/>
      <site name="platform_1a" class="joint_site" pos="0.12 -0.025 0"/>
      <site name="platform_1b" class="joint_site" pos="0.12 0.025 0"/>
      <site name="platform_2a" class="joint_site" pos="0.025 0.12 0"/>
      <site name="platform_2b" class="joint_site" pos="-0.025 0.12 0"/>
      <site name="platform_3a" class="joint_site" pos="-0.12 0.025 0"/>
      <site name="platform_3b" class="joint_site" pos="-0.12 -0.025 0"/>
    </body>
  </worldbody>

  <equality>
    <connect name="loop_1a" class="delta_3rrpar" site1="rod_1a_end" site2="platform_1a"/>
    <connect name="loop_1b" class="delta_3rrpar" site1="rod_1b_end" site2="platform_1b"/>
    <connect name="loop_2a" class="delta_3rrpar" site1="rod_2a_end" site2="platform_2a"/>
    <connect name="loop_2b" class="delta_3rrpar" site1="rod_2b_end" site2="platform_2b"/>
    <connect name="loop_3a" class="delta_3rrpar" site1="rod_3a_end" site2="platform_3a"/>
    <connect name="loop_3b" class="delta_3rrpar" site1="rod_3b_end" site2="platform_3b"/>
  </equality>

  <actuator>
    <motor name="tau_1" joint="q11" gear="1" ctrlrange="-10 10"/>
    <motor name="tau_2" joint="q12" gear="1" ctrlrange="-10 10"/>
    <motor name="tau_3" joint="q13" gear="1" ctrlrange="-10 10"/>
  </actuator>

  <sensor>
    <jointpos name="q11_pos" joint="q11"/>
    <jointpos name="q12_pos" joint="q12"/>
    <jointpos name="q13_pos" joint="q13"/>
    <jointvel name="q11_vel" joint="q11"/>
    <jointvel name="q12_vel" joint="q12"/>
    <jointvel name="q13_vel" joint="q13"/>
    <frameangacc name="q11_acc" objtype="body" objname="upper_1"/>
    <frameangacc name="q12_acc" objtype="body" objname="upper_2"/>
    <frameangacc name="q13_acc" objtype="body" objname="upper_3"/>
    <framepos name="platform_pos" objtype="site" objname="platform_center"/>
    <framelinvel name="platform_vel" objtype="site" objname="platform_center"/>
  </sensor>

  <keyframe>
    <key name="home" qpos="-0.958119548864 -0.0713104223137 0 -0.0713104223137 0 -0.958119548864 -0.0713104223137 0 -0.0713104223137 0 -0.958119548864 -0.0713104223137 0 -0.0713104223137 0 0 0 -0.29 1 0 0 0"/>
  </keyframe>
</mujoco>
