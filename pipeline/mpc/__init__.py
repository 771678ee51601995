"""Closed-loop control of the mixed platoon (paper Sec. 3-4, eq. 12-22)."""
