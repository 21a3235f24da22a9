"""Offline analysis of rover bags (no rclpy): read, compute wheel metrics, report,
identify soil parameters, replay against the model.

Modules: :mod:`.reader` (rosbag2 MCAP/sqlite3 through rosbags, damaged bags),
:mod:`.topicmap` (which topics/joints hold what), :mod:`.wheels` (slip, skid
and contact kinematics from recorded states), :mod:`.metrics` (streaming
per-sample rows and summaries), :mod:`.report` (HTML with embedded PNG),
:mod:`.analyze` (the ``terrasim analyze`` pipeline), :mod:`.identify`
(soil identification), :mod:`.replay` (re-simulation of a bag's commands).
See docs/analysis.md.
"""
