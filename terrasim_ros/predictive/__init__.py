"""Predictive display for delayed teleoperation (issue 9).

ROS-free core (imports no rclpy):

- :mod:`.commands`: command events stamped at send time, the history, and the
  schedule the remote rover will execute (arrival = send + uplink latency);
- :mod:`.telemetry`: one telemetry sample and its conversion to a ``RoverState``;
- :mod:`.ensemble`: perturbed soil / DEM members, the rollout of one member
  and the rollout backend (serial today; a batched backend slots in);
- :mod:`.calibration`: online soil calibration (phi, k) from the delayed
  telemetry, which re-centres the ensemble;
- :mod:`.predictor`: the predictor (committed window, horizon, envelope, risk)
  and the one-call what-if;
- :mod:`.baselines`: kinematic dead reckoning (unicycle), the usual baseline.

ROS shell: :mod:`terrasim_ros.predictor_node` (executable ``predictor``) and
:mod:`terrasim_ros.delay_relay` (executable ``delay_relay``).
"""
__all__ = ['CommandEvent', 'CommandHistory', 'Telemetry', 'Prediction', 'Predictor', 'PredictorConfig']

from terrasim_ros.predictive.commands import CommandEvent, CommandHistory  # noqa: F401
from terrasim_ros.predictive.telemetry import Telemetry  # noqa: F401
from terrasim_ros.predictive.predictor import Prediction, Predictor, PredictorConfig  # noqa: F401
