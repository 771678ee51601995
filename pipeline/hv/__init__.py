"""Human-driven vehicle (HV) models: eq. (1) transfer function, eq. (2)-(3) ARX."""

from pipeline.hv.arx import ARX
from pipeline.hv.tf import HumanTF

__all__ = ["ARX", "HumanTF"]
