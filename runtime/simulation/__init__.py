"""hybridgen.runtime.simulation: Pinocchio plants for any robot, one integrator, one loop.

The plant is the task's Pinocchio robot (``RobotPlant``: ABA) or the robot with one piece it
acts on, each a KKT system over the same ``State`` (q, v and the piece's coordinates y,
y_dot): face-vertex contacts with a fixed or moving environment body (``ContactPlant``,
``Environment``, ``TranslatingEnvironment``; papers 000, 004), a contact wrench basis fixed in
the tool or the world (``FrameContactPlant``; 000), a dynamic environment whose coordinates s
give the frame's pose Gamma(s) (``CoupledPlant``, ``DynamicEnvironment``, ``Crank``,
``SpringPlate``; 003), a frictionless compliant plane (``PlanePlant``, ``CompliantPlane``;
002), a constraint surface (``SurfacePlant``, ``Surface``; 001), a grasped
object on a plane (``HandPlant``; 001 Sec. 5) or an end effector on a compliant wrist touching
an environment body (``WristPlant``; 004 Fig. 3b). ``simulate`` closes a sampled loop on any of
them with ``rk4_step`` (RK4, torque held over the sample, q on the configuration manifold).
Imports neither casadi, sympy nor ``hybridgen.derive``: the scenarios hand it numbers and
callables.
"""

from .compliant_plane import CompliantPlane, PlanePlant
from .contact import (
    ContactDynamics,
    ContactPlant,
    Environment,
    FrameContactPlant,
    TranslatingEnvironment,
    Vertex,
    measured_wrench,
    object_inertia,
)
from .dynamic_environment import (
    CoupledDynamics,
    CoupledPlant,
    Crank,
    DynamicEnvironment,
    SpringPlate,
)
from .grasp import Grasp, HandDynamics, HandPlant, object_model
from .integrator import Controller, State, System, Trajectory, rk4_step, simulate
from .robot import RobotPlant
from .surface import Surface, SurfaceDynamics, SurfacePlant
from .wrist import EndEffector, WristPlant, rest_state, wrist_model

__all__ = [
    "CompliantPlane",
    "ContactDynamics",
    "ContactPlant",
    "Controller",
    "CoupledDynamics",
    "CoupledPlant",
    "Crank",
    "DynamicEnvironment",
    "EndEffector",
    "Environment",
    "FrameContactPlant",
    "Grasp",
    "HandDynamics",
    "HandPlant",
    "PlanePlant",
    "RobotPlant",
    "SpringPlate",
    "State",
    "Surface",
    "SurfaceDynamics",
    "SurfacePlant",
    "System",
    "Trajectory",
    "TranslatingEnvironment",
    "Vertex",
    "WristPlant",
    "measured_wrench",
    "object_inertia",
    "object_model",
    "rest_state",
    "rk4_step",
    "simulate",
    "wrist_model",
]
