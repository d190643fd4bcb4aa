"""flexarm: compiled dynamics of serial robot arms with flexible links.

Importing flexarm does not import SymPy: SymPy is needed only to generate a model.
"""
__version__ = "0.1.0"

from .arms import default_arm, deluca_siciliano_arm, spin_up_beam  # noqa: E402
from .build import build, load  # noqa: E402
from .fmu import export_fmu  # noqa: E402
from .model import Model, ModelEvaluationError  # noqa: E402
from .results import SimulationResult, SolverStats  # noqa: E402
from .robot import (FAMILIES, DampingRatios, Joint, Link, ModeCounts, Robot, RobotDescriptionError, Section,  # noqa: E402
                    default_robot, load_robot)
from .integration import SimulationError  # noqa: E402
from .simulate import simulate  # noqa: E402
from .sweep import sweep  # noqa: E402  (flexarm.sweep is the function; its module: import from flexarm.sweep)
from .torques import CallableTorque, TorqueInput, TorqueTable, bang_bang, constant_torque  # noqa: E402

__all__ = ["FAMILIES", "CallableTorque", "DampingRatios", "Joint", "Link", "Model", "ModelEvaluationError", "ModeCounts",
           "Robot", "RobotDescriptionError", "Section", "SimulationError", "SimulationResult", "SolverStats",
           "TorqueInput", "TorqueTable", "__version__", "bang_bang", "build", "constant_torque",
           "default_arm", "default_robot", "deluca_siciliano_arm", "export_fmu", "load", "load_robot", "simulate",
           "spin_up_beam", "sweep"]
