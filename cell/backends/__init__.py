"""Device backends: simulated (MuJoCo), UR via ur_rtde, Robotiq URCap socket, Azure Kinect, recorded captures."""
