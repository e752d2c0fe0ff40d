<!-- The lander of configs/lander_legs.toml as a MuJoCo model (configs/lander_legs_mujoco.toml).
     The body: a free joint, 12 kg. Each leg: a child body on a slide joint along z (the prismatic
     joint, coordinate = the leg's rise relative to the body, limits -0.05..0.10 m) whose joint
     spring and damper are the strut (2e4 N/m, 300 N s/m, relaxed at t = 0, as the scene's strut
     with its free length the length at t = 0). Leg frames sit at the footpad centres, the scene
     bodies' reference points. The DEM owns the soil contact: geoms have contype 0. -->
<mujoco model="lander_legs">
  <option integrator="implicitfast"/>
  <default>
    <geom contype="0" conaffinity="0" mass="0"/>
    <joint type="slide" axis="0 0 1" limited="true" range="-0.05 0.10" stiffness="2e4" damping="300"
           springref="0" solreflimit="0.0004 1"/>
  </default>
  <worldbody>
    <body name="lander" pos="0 0 0.62">
      <freejoint/>
      <inertial pos="0 0 0" mass="12" diaginertia="0.6 0.6 1.0"/>
      <geom type="box" size="0.3 0.3 0.05"/>
      <body name="leg_ne" pos="0.3 0.3 -0.3">
        <joint name="strut_ne"/>
        <inertial pos="0 0 0" mass="0.5" diaginertia="2e-3 2e-3 1e-3"/>
        <geom type="sphere" size="0.06"/>
      </body>
      <body name="leg_nw" pos="-0.3 0.3 -0.3">
        <joint name="strut_nw"/>
        <inertial pos="0 0 0" mass="0.5" diaginertia="2e-3 2e-3 1e-3"/>
        <geom type="sphere" size="0.06"/>
      </body>
      <body name="leg_sw" pos="-0.3 -0.3 -0.3">
        <joint name="strut_sw"/>
        <inertial pos="0 0 0" mass="0.5" diaginertia="2e-3 2e-3 1e-3"/>
        <geom type="sphere" size="0.06"/>
      </body>
      <body name="leg_se" pos="0.3 -0.3 -0.3">
        <joint name="strut_se"/>
        <inertial pos="0 0 0" mass="0.5" diaginertia="2e-3 2e-3 1e-3"/>
        <geom type="sphere" size="0.06"/>
      </body>
    </body>
  </worldbody>
</mujoco>
