# A risk map: the sampled projection of a stochastic feature map on a grid
# (paper section 3.1). Cell (i, j) = row i (y), column j (x), row-major,
# origin at info.origin (the cell [0, 0] corner), as nav_msgs/OccupancyGrid.
# header.frame_id: "map" for the global map, the leader's body frame
# "robot0/base_link" for the local, leader-centric map.
std_msgs/Header header

# Resolution [m/cell], width, height [cells], origin pose in header.frame_id.
nav_msgs/MapMetaData info

# Probability that the cell holds a feature, in [0, 1], width*height entries.
float32[] risk

# Binomial standard error of each risk estimate, sqrt(p (1 - p) / samples).
float32[] standard_error

# Number of samples of the map's joint Gaussian used for the estimate.
uint32 samples
