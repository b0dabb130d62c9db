"""Simulator of Pioneer 3-AT robots with SICK LMS-200 / Hokuyo URG-04LX lasers in office worlds, and the a-priori stochastic map builder and server."""
