# The a-priori feature-based stochastic map M_F^B = {y_M^B, P_M^B} (paper eq. 4).
# header.frame_id: the base frame B, "map" (REP 105).
std_msgs/Header header

# Map features in frame B. features[i].covariance repeats the i-th 2x2
# diagonal block of joint_covariance for convenience.
Feature[] features

# Full joint covariance of the stacked parameter vector
# [params_0, params_1, ..., params_{n-1}] (dimension 2n), row-major, 2n*2n
# entries, units as in Feature (m^2, m*rad, rad^2). The off-diagonal blocks
# are the cross-correlations that make the map noise time-correlated.
float64[] joint_covariance

# Seed and generator that produced this map (provenance, for reproducibility).
uint32 seed
string source
