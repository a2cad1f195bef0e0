"""Vehicle descriptions: the spec dataclasses, the TOML vehicle-file loader and the shared checks."""

from .loader import as_spec, load_vehicle, vehicle_names
from ..spec import BodySpec, InitialSpec, JointSpec, PayloadSpec, Shape, SolverSpec, VehicleSpec
from .validate import fold_point_mass, validate_vehicle, with_payloads

__all__ = ["as_spec", "load_vehicle", "vehicle_names", "validate_vehicle", "with_payloads", "fold_point_mass", "BodySpec",
           "InitialSpec", "JointSpec", "PayloadSpec", "Shape", "SolverSpec", "VehicleSpec"]
