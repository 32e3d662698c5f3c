"""Calibration: the pose library, a recorded calibration, per-finger datasets, fitting and the calibration file.

Sits beside the pipeline: it uses the hand models and HKVM, and produces the per-operator calibration
that the Res-GP and GP retargeters load. The pipeline never imports it.
"""
