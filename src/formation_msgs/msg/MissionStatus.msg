# Mission progress, published by the planners and the leader controller.
# header.frame_id: "map".
std_msgs/Header header

uint8 IDLE=0        # no goal / no map yet
uint8 PLANNING=1    # computing a global plan
uint8 EXECUTING=2   # following the plan
uint8 REPLANNING=3  # local dead end: global plan being recomputed
uint8 REACHED=4     # goal reached
uint8 FAILED=5      # no path at any risk threshold, or a bad request

# One of the constants above.
uint8 state

# Human-readable reason for the state (e.g. why planning failed).
string reason

# Index of the global-path waypoint currently targeted, and their count.
int32 current_waypoint
uint32 waypoint_count

# Risk threshold of the global plan (traversable iff risk < threshold) [1].
float64 risk_threshold

# Number of global replans since the mission started.
uint32 replans

# Straight-line distance from the leader to the goal [m].
float64 distance_to_goal
