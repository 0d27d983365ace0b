"""4WS4WD two-track vehicle plant with combined-slip tyres, actuators, faults and sensors, and the lockstep simulator node that closes the loop."""
