"""ROS 2 nodes of amphib_dynamics: thin adapters, the only modules importing rclpy."""
