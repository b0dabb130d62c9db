"""Per-robot feature observers and the leader MD-EKF: leader-centric formation state, JCBB data association, EKF / MD-EKF / Schmidt filters, feature fusion, consistency benchmark."""
