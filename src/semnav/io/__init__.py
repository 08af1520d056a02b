"""Input and output adapters: rosbag and KITTI readers, scan assembly, ONNX export, the ROS 2 node.
Artifact folders and atomic writes are the foundation module `semnav.artifacts`."""
