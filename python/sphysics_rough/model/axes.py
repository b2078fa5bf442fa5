"""The axis convention, stated once: x streamwise, the last axis vertical (z); in 3D the middle
axis is spanwise (y). The flume literature's y (vertical) is this z, its z (lateral) this y."""

#: coordinate names per dimension
AXIS_NAMES = {2: ("x", "z"), 3: ("x", "y", "z")}
#: velocity component names per dimension
VELOCITY_NAMES = {2: ("u", "w"), 3: ("u", "v", "w")}

__all__ = ["AXIS_NAMES", "VELOCITY_NAMES"]
