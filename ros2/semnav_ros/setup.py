"""ament_python package of the semnav ROS 2 node: `ros2 run semnav_ros navigator`.

The node itself is `semnav.io.ros2_node` in the semnav library (pip-installed into the
Python that ROS uses); this package adds the executable, the launch file and the
parameters, so colcon installs them where `ros2 run` and `ros2 launch` look.
"""

from glob import glob

from setuptools import setup

package_name = "semnav_ros"

setup(
    name=package_name,
    version="0.1.0",
    packages=[package_name],
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/launch", glob("launch/*.launch.py")),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="semnav maintainers",
    maintainer_email="semnav@example.com",
    description="ROS 2 node of semnav: semantic-centric navigation on maps that cannot be trusted",
    license="MIT",
    entry_points={"console_scripts": ["navigator = semnav_ros.navigator:main"]},
)
