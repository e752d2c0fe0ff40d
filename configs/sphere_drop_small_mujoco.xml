<!-- The steel sphere of configs/sphere_drop_small_mujoco.toml as a MuJoCo body. The body frame
     is the scene body's reference point and axes; the inertial element gives the scene's mass
     and inertia (the adapter checks they agree). The DEM server owns the contact with the soil,
     so the geom is for viewing only (contype 0). The scene sets the initial state and gravity;
     the timestep is the coupling interval over multibody.substeps. -->
<mujoco model="sphere_drop_small">
  <option integrator="RK4"/>
  <worldbody>
    <body name="sphere">
      <freejoint/>
      <inertial pos="0 0 0" mass="0.5105" diaginertia="1.276e-4 1.276e-4 1.276e-4"/>
      <geom type="sphere" size="0.025" contype="0" conaffinity="0" mass="0"/>
    </body>
  </worldbody>
</mujoco>
