"""Sensor models: the rig (extrinsics), lidar, radar, odometry, labels and the capture clock."""
