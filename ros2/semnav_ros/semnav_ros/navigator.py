"""`ros2 run semnav_ros navigator`: the semnav navigator node (semnav.io.ros2_node.main)."""


def main(args=None):
    try:
        from semnav.io.ros2_node import main as node_main
    except ImportError as e:
        raise SystemExit("semnav_ros: the semnav library is not importable from this Python; install it into "
                         "the Python ROS uses (pip install -e <semnav repository>, see docs/ROS2.md)") from e
    node_main(args)


if __name__ == "__main__":
    main()
