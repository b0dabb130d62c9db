# A planar pose with its 3x3 covariance (REP 103).
# The frame is stated by the carrying message.

# Position [m] and heading (yaw, counter-clockwise from x) [rad].
float64 x
float64 y
float64 theta

# Covariance of [x, y, theta], row-major 3x3: m^2, m^2*..., rad^2.
float64[9] covariance
