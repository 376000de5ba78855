<!-- Unitree Go2 for reasan: collision primitives only, SI units. Sources of every number: README.md. -->
<mujoco model="go2">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.005" iterations="6" ls_iterations="8" cone="pyramidal">
    <flag eulerdamp="disable"/>
  </option>

  <default>
    <default class="go2">
      <!-- contype 1 / conaffinity 0: the robot touches the world but not itself (self-collision off). -->
      <!-- friction 0.725: the centre of the U(0.2, 1.25) training randomisation (README.md: measured choice). -->
      <geom contype="1" conaffinity="0" condim="3" priority="1" friction="0.725 0.005 0.0001" group="1"/>
      <joint armature="0.01" damping="0" frictionloss="0"/>
      <motor ctrlrange="-23.5 23.5"/>
      <default class="hip">
        <joint axis="1 0 0" range="-1.0472 1.0472"/>
      </default>
      <default class="front_thigh">
        <joint axis="0 1 0" range="-1.5708 3.4907"/>
      </default>
      <default class="rear_thigh">
        <joint axis="0 1 0" range="-0.5236 4.5379"/>
      </default>
      <default class="calf">
        <joint axis="0 1 0" range="-2.7227 -0.83776"/>
      </default>
      <default class="foot">
        <geom type="sphere" size="0.022" condim="3" density="0"/>
      </default>
    </default>
  </default>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.25 0.28 0.32" rgb2="0.18 0.2 0.23" width="512" height="512"/>
    <material name="grid" texture="grid" texrepeat="1 1" texuniform="true"/>
    <material name="body" rgba="0.75 0.75 0.78 1"/>
    <material name="dark" rgba="0.12 0.12 0.13 1"/>
  </asset>

  <worldbody>
    <light name="sun" pos="0 0 6" dir="0 0 -1" directional="true"/>
    <!-- Ground: friction 1.0 as the release; robot geoms have priority 1, so their (randomised) friction rules. -->
    <geom name="floor" type="plane" size="0 0 0.05" material="grid" contype="0" conaffinity="1" group="0"/>

    <body name="base" pos="0 0 0.40" childclass="go2">
      <camera name="track" pos="-1.2 -1.6 0.8" xyaxes="0.8 -0.6 0 0.25 0.33 0.91" mode="trackcom"/>
      <inertial pos="0.021112 0 -0.005366" quat="-0.000543471 0.713435 -0.00173769 0.700719" mass="6.921"
                diaginertia="0.107027 0.0980771 0.0244531"/>
      <freejoint name="root"/>
      <geom name="base" type="box" size="0.1881 0.04675 0.057" material="body"/>
      <site name="imu" pos="-0.02557 0 0.04232"/>
      <body name="head">
        <geom name="head_upper" density="0" type="cylinder" size="0.05 0.045" pos="0.285 0 0.01" quat="1 1 0 0" material="body"/>
        <geom name="head_lower" density="0" type="sphere" size="0.047" pos="0.293 0 -0.06" material="dark"/>
      </body>

      <body name="FL_hip" pos="0.1934 0.0465 0">
        <inertial pos="-0.0054 0.00194 -0.000105" quat="0.497014 0.499245 0.505462 0.498237" mass="0.678"
                  diaginertia="0.00088403 0.000596003 0.000479967"/>
        <joint name="FL_hip_joint" class="hip"/>
        <geom name="FL_hip" type="cylinder" size="0.046 0.02" pos="0 0.08 0" quat="1 1 0 0" material="dark"/>
        <body name="FL_thigh" pos="0 0.0955 0">
          <inertial pos="-0.00374 -0.0223 -0.0327" quat="0.829533 0.0847635 -0.0200632 0.551623" mass="1.152"
                    diaginertia="0.00594973 0.00584149 0.000878787"/>
          <joint name="FL_thigh_joint" class="front_thigh"/>
          <geom name="FL_thigh" type="box" size="0.1065 0.01225 0.017" pos="0 0 -0.1065" quat="0.707107 0 0.707107 0" material="body"/>
          <body name="FL_calf" pos="0 0 -0.213">
            <inertial pos="0.00629595 -0.000622121 -0.141417" quat="0.710672 0.00154099 -0.00450087 0.703508" mass="0.241352"
                      diaginertia="0.0014901 0.00146356 5.31397e-05"/>
            <joint name="FL_calf_joint" class="calf"/>
            <geom name="FL_calf" type="capsule" size="0.012" fromto="0.008 0 -0.01 0.018 0 -0.18" material="dark"/>
            <body name="FL_foot" pos="0 0 -0.213">
              <geom name="FL_foot" class="foot" material="dark"/>
              <site name="FL_foot" size="0.01"/>
            </body>
          </body>
        </body>
      </body>

      <body name="FR_hip" pos="0.1934 -0.0465 0">
        <inertial pos="-0.0054 -0.00194 -0.000105" quat="0.498237 0.505462 0.499245 0.497014" mass="0.678"
                  diaginertia="0.00088403 0.000596003 0.000479967"/>
        <joint name="FR_hip_joint" class="hip"/>
        <geom name="FR_hip" type="cylinder" size="0.046 0.02" pos="0 -0.08 0" quat="1 1 0 0" material="dark"/>
        <body name="FR_thigh" pos="0 -0.0955 0">
          <inertial pos="-0.00374 0.0223 -0.0327" quat="0.551623 -0.0200632 0.0847635 0.829533" mass="1.152"
                    diaginertia="0.00594973 0.00584149 0.000878787"/>
          <joint name="FR_thigh_joint" class="front_thigh"/>
          <geom name="FR_thigh" type="box" size="0.1065 0.01225 0.017" pos="0 0 -0.1065" quat="0.707107 0 0.707107 0" material="body"/>
          <body name="FR_calf" pos="0 0 -0.213">
            <inertial pos="0.00629595 0.000622121 -0.141417" quat="0.703508 -0.00450087 0.00154099 0.710672" mass="0.241352"
                      diaginertia="0.0014901 0.00146356 5.31397e-05"/>
            <joint name="FR_calf_joint" class="calf"/>
            <geom name="FR_calf" type="capsule" size="0.012" fromto="0.008 0 -0.01 0.018 0 -0.18" material="dark"/>
            <body name="FR_foot" pos="0 0 -0.213">
              <geom name="FR_foot" class="foot" material="dark"/>
              <site name="FR_foot" size="0.01"/>
            </body>
          </body>
        </body>
      </body>

      <body name="RL_hip" pos="-0.1934 0.0465 0">
        <inertial pos="0.0054 0.00194 -0.000105" quat="0.505462 0.498237 0.497014 0.499245" mass="0.678"
                  diaginertia="0.00088403 0.000596003 0.000479967"/>
        <joint name="RL_hip_joint" class="hip"/>
        <geom name="RL_hip" type="cylinder" size="0.046 0.02" pos="0 0.08 0" quat="1 1 0 0" material="dark"/>
        <body name="RL_thigh" pos="0 0.0955 0">
          <inertial pos="-0.00374 -0.0223 -0.0327" quat="0.829533 0.0847635 -0.0200632 0.551623" mass="1.152"
                    diaginertia="0.00594973 0.00584149 0.000878787"/>
          <joint name="RL_thigh_joint" class="rear_thigh"/>
          <geom name="RL_thigh" type="box" size="0.1065 0.01225 0.017" pos="0 0 -0.1065" quat="0.707107 0 0.707107 0" material="body"/>
          <body name="RL_calf" pos="0 0 -0.213">
            <inertial pos="0.00629595 -0.000622121 -0.141417" quat="0.710672 0.00154099 -0.00450087 0.703508" mass="0.241352"
                      diaginertia="0.0014901 0.00146356 5.31397e-05"/>
            <joint name="RL_calf_joint" class="calf"/>
            <geom name="RL_calf" type="capsule" size="0.012" fromto="0.008 0 -0.01 0.018 0 -0.18" material="dark"/>
            <body name="RL_foot" pos="0 0 -0.213">
              <geom name="RL_foot" class="foot" material="dark"/>
              <site name="RL_foot" size="0.01"/>
            </body>
          </body>
        </body>
      </body>

      <body name="RR_hip" pos="-0.1934 -0.0465 0">
        <inertial pos="0.0054 -0.00194 -0.000105" quat="0.499245 0.497014 0.498237 0.505462" mass="0.678"
                  diaginertia="0.00088403 0.000596003 0.000479967"/>
        <joint name="RR_hip_joint" class="hip"/>
        <geom name="RR_hip" type="cylinder" size="0.046 0.02" pos="0 -0.08 0" quat="1 1 0 0" material="dark"/>
        <body name="RR_thigh" pos="0 -0.0955 0">
          <inertial pos="-0.00374 0.0223 -0.0327" quat="0.551623 -0.0200632 0.0847635 0.829533" mass="1.152"
                    diaginertia="0.00594973 0.00584149 0.000878787"/>
          <joint name="RR_thigh_joint" class="rear_thigh"/>
          <geom name="RR_thigh" type="box" size="0.1065 0.01225 0.017" pos="0 0 -0.1065" quat="0.707107 0 0.707107 0" material="body"/>
          <body name="RR_calf" pos="0 0 -0.213">
            <inertial pos="0.00629595 0.000622121 -0.141417" quat="0.703508 -0.00450087 0.00154099 0.710672" mass="0.241352"
                      diaginertia="0.0014901 0.00146356 5.31397e-05"/>
            <joint name="RR_calf_joint" class="calf"/>
            <geom name="RR_calf" type="capsule" size="0.012" fromto="0.008 0 -0.01 0.018 0 -0.18" material="dark"/>
            <body name="RR_foot" pos="0 0 -0.213">
              <geom name="RR_foot" class="foot" material="dark"/>
              <site name="RR_foot" size="0.01"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <!-- Torque motors in policy joint order; the PD law and the DC-motor curve are applied in reasan.sim.actuator. -->
  <actuator>
    <motor name="FL_hip" joint="FL_hip_joint" class="go2"/>
    <motor name="FR_hip" joint="FR_hip_joint" class="go2"/>
    <motor name="RL_hip" joint="RL_hip_joint" class="go2"/>
    <motor name="RR_hip" joint="RR_hip_joint" class="go2"/>
    <motor name="FL_thigh" joint="FL_thigh_joint" class="go2"/>
    <motor name="FR_thigh" joint="FR_thigh_joint" class="go2"/>
    <motor name="RL_thigh" joint="RL_thigh_joint" class="go2"/>
    <motor name="RR_thigh" joint="RR_thigh_joint" class="go2"/>
    <motor name="FL_calf" joint="FL_calf_joint" class="go2"/>
    <motor name="FR_calf" joint="FR_calf_joint" class="go2"/>
    <motor name="RL_calf" joint="RL_calf_joint" class="go2"/>
    <motor name="RR_calf" joint="RR_calf_joint" class="go2"/>
  </actuator>

  <sensor>
    <!-- Net contact force per body (world frame); "found" counts contacts. Order = go2.CONTACT_BODIES. -->
    <contact name="contact_base" body1="base" data="found force" reduce="netforce" num="1"/>
    <contact name="contact_head" body1="head" data="found force" reduce="netforce" num="1"/>
    <contact name="contact_FL_hip" body1="FL_hip" data="found force" reduce="netforce" num="1"/>
    <contact name="contact_FR_hip" body1="FR_hip" data="found force" reduce="netforce" num="1"/>
    <contact name="contact_RL_hip" body1="RL_hip" data="found force" reduce="netforce" num="1"/>
    <contact name="contact_RR_hip" body1="RR_hip" data="found force" reduce="netforce" num="1"/>
    <contact name="contact_FL_thigh" body1="FL_thigh" data="found force" reduce="netforce" num="1"/>
    <contact name="contact_FR_thigh" body1="FR_thigh" data="found force" reduce="netforce" num="1"/>
    <contact name="contact_RL_thigh" body1="RL_thigh" data="found force" reduce="netforce" num="1"/>
    <contact name="contact_RR_thigh" body1="RR_thigh" data="found force" reduce="netforce" num="1"/>
    <contact name="contact_FL_calf" body1="FL_calf" data="found force" reduce="netforce" num="1"/>
    <contact name="contact_FR_calf" body1="FR_calf" data="found force" reduce="netforce" num="1"/>
    <contact name="contact_RL_calf" body1="RL_calf" data="found force" reduce="netforce" num="1"/>
    <contact name="contact_RR_calf" body1="RR_calf" data="found force" reduce="netforce" num="1"/>
    <contact name="contact_FL_foot" body1="FL_foot" data="found force" reduce="netforce" num="1"/>
    <contact name="contact_FR_foot" body1="FR_foot" data="found force" reduce="netforce" num="1"/>
    <contact name="contact_RL_foot" body1="RL_foot" data="found force" reduce="netforce" num="1"/>
    <contact name="contact_RR_foot" body1="RR_foot" data="found force" reduce="netforce" num="1"/>
    <!-- Foot positions and linear velocities in the world frame. -->
    <framepos name="pos_FL_foot" objtype="site" objname="FL_foot"/>
    <framepos name="pos_FR_foot" objtype="site" objname="FR_foot"/>
    <framepos name="pos_RL_foot" objtype="site" objname="RL_foot"/>
    <framepos name="pos_RR_foot" objtype="site" objname="RR_foot"/>
    <framelinvel name="vel_FL_foot" objtype="site" objname="FL_foot"/>
    <framelinvel name="vel_FR_foot" objtype="site" objname="FR_foot"/>
    <framelinvel name="vel_RL_foot" objtype="site" objname="RL_foot"/>
    <framelinvel name="vel_RR_foot" objtype="site" objname="RR_foot"/>
  </sensor>
</mujoco>
