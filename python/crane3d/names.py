"""The names of the state (31), the controls and the measured outputs, as the CSV files,
the FMU, the python-control systems and the identification use them (one list)."""

STATE_NAMES = (
    "x_M",
    "y_M",
    "alpha_x",
    "alpha_y",
    "xdot_M",
    "ydot_M",
    "alphadot_x",
    "alphadot_y",
)
INPUT_NAMES = ("u_x", "u_y")
# what the encoders of a lab crane measure: the cart positions and the angles of eq. (4)
SENSOR_NAMES = ("x_M", "y_M", "beta_x", "beta_y")
