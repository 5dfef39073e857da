"""Swing estimation without the camera (thesis §7.3.2), the fallback when vision is lost.

Two estimators of the load's swing from what the vehicle has on board, pure functions over
numpy arrays (no I/O, no clocks):

* :mod:`loadcam.estimate.esn`: the thesis' recurrent estimator, an echo state network whose
  linear readout is fitted offline by ridge regression on black-box logs where vision was
  valid (``loadcam train``, :mod:`loadcam.control.train`, beside the black box it reads) and refined in flight by
  recursive least squares while vision is valid (the readout-only, on-line counterpart of
  the thesis' RTRL; ``docs/estimate.md`` says why not BPTT);
* :mod:`loadcam.estimate.pendulum`: the physics predictor, the cable pendulum driven by the
  vehicle's measured acceleration, run open loop from the last vision state.

:mod:`loadcam.estimate.fallback` chooses between vision and the two with one function
(``select``), each camera-free estimate carrying a predicted error; one past the bound
(``estimate.max_error_rad``) is never used. The package sits below the controller: it
imports nothing of ``loadcam.control`` (the controller calls it). :mod:`loadcam.estimate.model` is the versioned
model file (format in ``docs/estimate.md``).

Angles follow :mod:`loadcam.control.swing`: ``angle_n = atan2(load_n, load_d)`` (tilt
towards north), ``angle_e = atan2(load_e, load_d)``, rad; rates rad/s; NED earth frame.
"""
