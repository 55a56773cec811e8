"""Camera-to-arm calibration: pixels → table millimetres, image directions → gripper angles."""
