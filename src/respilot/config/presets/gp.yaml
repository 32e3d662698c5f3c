# GP baseline: per finger, a constant-mean GP from the digit angles straight to the robot finger's V rows.
# Fitted by `respilot calibrate` together with Res-GP (same fitter) and read from the calibration file.
method: gp
