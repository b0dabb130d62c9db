# Features extracted from one laser scan of one robot.
# header.frame_id: the observing robot's body frame, e.g. "robot1/base_link"
#                  (x forward, y left, z up; REP 103).
# header.stamp:    the stamp of the scan the features come from (sim time).
std_msgs/Header header

# Robot that observed the features, e.g. "robot1".
string robot_id

# Laser that produced them, e.g. "scan" (SICK LMS-200) or "scan_hokuyo".
string sensor

# Features in header.frame_id; each with its own 2x2 covariance. Features of
# one scan are treated as mutually independent.
Feature[] features
