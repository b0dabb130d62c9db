# One geometric feature with its 2x2 covariance (REP 103: metres, radians).
# The frame is the one in the header of the message that carries the feature
# (a robot's base_link for observations, map for the a-priori map).
#
# Parameterisation (the estimated quantity is `params`):
#   POINT: params = [x, y]          [m, m]     a corner point.
#   LINE:  params = [rho, alpha]    [m, rad]   the infinite line
#          x*cos(alpha) + y*sin(alpha) = rho with rho >= 0 and alpha in (-pi, pi].
#          The segment extent is carried in `endpoints` for association and
#          rasterisation only; it is not part of the estimate.

uint8 POINT=0
uint8 LINE=1

# Feature kind: POINT or LINE.
uint8 type

# Map feature id this feature is (map) or was paired with (fused view);
# -1 when unknown / unpaired (raw observations).
int32 id

# Estimated parameters, see above: [x, y] in m, or [rho (m), alpha (rad)].
float64[2] params

# Covariance of params, row-major 2x2: [m^2, m^2] or [m^2, m*rad, rad^2].
float64[4] covariance

# LINE only: segment end points [x0, y0, x1, y1] in m, same frame as params.
# POINT: all zero.
float64[4] endpoints
