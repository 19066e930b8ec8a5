"""ROS 2 nodes of amphib_rollid (the only modules importing rclpy)."""
