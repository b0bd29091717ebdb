"""ROS 2 glue shared by the nodes: QoS, message conversion, parameters, diagnostics, spinning."""
