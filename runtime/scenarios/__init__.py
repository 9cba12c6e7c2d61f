"""hybridgen.runtime.scenarios: closed loops of a task's generated controllers on the plants
of ``hybridgen.runtime.simulation``, their plots and summaries; the only runtime code that
imports ``hybridgen.derive`` (for the Task and the sympy surfaces and environments).

- ``tracking``: computed torque with ``inverse_dynamics``.
- ``contact``: 000's rod (``rod_scenario``) and 004's push (``push_scenario``).
- ``surfaces``: 001's examples (``cole_scenario``) and the hand (``hand_scenario``).
- ``dynamic_environment``: 003's crank, spring plate and rigid plane; ``environments``: a
  task's [environment] as the plant's numeric environment; ``planning``: 003's planner.
- ``closed_loop``: ``hybridgen simulate``: any task with a control function, measured against
  the error decay the scheme predicts.
- ``plots``: the figures.
- ``mujoco_scenes``: 004's push, 001's sphere and figure 8, 000's rod, 002's compliant
  plane and 003's crank and spring plate on MuJoCo against an OSC and an impedance baseline
  (docs/mujoco.md); ``mujoco_contact``: panda_plane's slides with friction, touchdown and
  contact loss (docs/real-contact.md); ``mujoco_rod``: the rod's ends with friction and R3's
  slip metric.
- ``dual_arm``: 000 Sec. 6, the dual-arm workcell on the generated workcell functions
  (Figs. 6-8); ``wrist``: 004 Fig. 3(b) on ``wrist_tick``.
"""
