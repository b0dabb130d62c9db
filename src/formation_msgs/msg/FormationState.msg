# Leader-centric probabilistic state of the formation (paper eq. 1).
# header.frame_id: the base frame B, "map". header.stamp: time of the
# observations (scan stamp) of the last update, or of the last prediction.
std_msgs/Header header

# Robot ids in state order; robot_ids[0] is the leader R0, e.g. "robot0".
string[] robot_ids

# Filter that produced the estimate: "ekf", "md_ekf" or "schmidt".
string filter

# Stacked state x_R, 3*(r+1) entries:
#   [x0, y0, theta0]   leader pose in frame B (map)      [m, m, rad]
#   [xj, yj, thetaj]   follower j pose relative to the leader, in the
#                      leader's body frame robot0/base_link, j = 1..r [m, m, rad]
float64[] state

# Joint covariance P_R of `state`, row-major, (3(r+1))^2 entries.
float64[] covariance

# Per-robot absolute poses in frame B with their 3x3 covariances, derived
# from (state, covariance) by pose compounding (first order); same order as
# robot_ids. Convenience only: not a second estimate.
Pose2DWithCovariance[] absolute_poses

# Map features paired in the last update, and the normalised innovation
# squared of that update (chi-square with `nis_dof` degrees of freedom).
uint32 matched_features
float64 nis
uint32 nis_dof
