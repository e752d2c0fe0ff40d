<!-- The four bodies of `cosim conformance multibody` (crates/orchestrator/src/conformance.rs),
     as free MuJoCo bodies: names, masses and inertias as the kit's scene gives them. The kit's
     scene sets the initial state and gravity (zero). Contacts are off: the bodies never touch. -->
<mujoco model="cosim_conformance">
  <option integrator="RK4"/>
  <default><geom contype="0" conaffinity="0"/></default>
  <worldbody>
    <body name="free"><freejoint/><inertial pos="0 0 0" mass="2" diaginertia="0.1 0.1 0.1"/></body>
    <body name="pushed"><freejoint/><inertial pos="0 0 0" mass="3" diaginertia="0.2 0.2 0.2"/></body>
    <body name="spun"><freejoint/><inertial pos="0 0 0" mass="1" diaginertia="0.02 0.02 0.02"/></body>
    <body name="tumbler"><freejoint/><inertial pos="0 0 0" mass="4" diaginertia="1 2 2.5"/></body>
  </worldbody>
</mujoco>
