"""Active-pantograph contact-force control built on the identified PRM.

Modules, one concept each:

- :mod:`.model`: the lumped pantograph it is designed on, the PRM or an N-mass chain (a
  three-mass fit), in one view (roles: frame = lowest mass, panhead, the mass below it);
- :mod:`.plants`: the identified chain as the closed loop's plant, with an actuator;
- :mod:`.options`: what the controller is designed for (actuator, sensors, weights), as frozen
  dataclasses with a unit under every field and one ``validate()``;
- :mod:`.observer`: the state estimator, a Kalman filter whose prediction step is the exported
  ``prm_advance`` (the compiled PRM, friction included) driven by the measured contact force;
- :mod:`.design`: the LQR with integral action on the contact-force error, designed on
  ``prm_linear`` plus the actuator, its transport delay and a mean catenary stiffness;
- :mod:`.law`: the controller's sample step as one CasADi Function, ``ctrl_update(state, meas,
  line) -> (state_next, u)``, and its speed schedule ``ctrl_line(v, L, d) -> line`` (the speed
  gate; the harmonic law's phasor rotations and gains): the C is generated from them, Python
  evaluates them, the analysis differentiates them;
- :mod:`.c_code`: the generated ``ctrl_law.c``, the hand-written C contract over it
  (``controller.c``/``controller.h``), the shared library and its ctypes wrapper;
- :mod:`.actuator`: the plant-side actuator in continuous time (delay, first-order lag,
  limits) between the controller's samples and the catenary's steps;
- :mod:`.closed_loop`: the sampled-data loop behind the catenary's one coupling interface, and
  passive/active runs with their statistics;
- :mod:`.stability`: eigenvalues of the closed-loop discrete system for perturbed plants, and
  the sensitivity of the contact force to the contact-force disturbance.
"""
