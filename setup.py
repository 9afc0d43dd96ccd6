"""The `eha` ROS 2 package (ament_python): EHA virtual actuator core, controllers and nodes."""

from glob import glob

from setuptools import find_packages, setup

package_name = "eha"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(include=["eha_sim", "eha_sim.*", "eha_controller", "eha_controller.*",
                                    "eha_msgs_py", "eha_msgs_py.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
    ],
    python_requires=">=3.10",
    # rclpy and the message packages come from ROS 2 Jazzy (the system's, or the PyPI wheels
    # in requirements-ros.txt): they are not install requirements of the package.
    install_requires=["setuptools", "numpy", "scipy", "PyYAML", "numba", "rosbags", "matplotlib",
                      "control", "dask", "distributed", "pyarrow", "tqdm"],
    zip_safe=True,
    maintainer="EHA virtual actuator developers",
    maintainer_email="eha-dev@example.com",
    description="ROS 2 virtual electro-hydrostatic actuator: nonlinear model, PID and gain-variable PID",
    license="Apache-2.0",
    extras_require={"test": ["pytest"]},
    entry_points={
        "console_scripts": [
            "eha = eha_sim.tools.cli:main",
            "plant_node = eha_sim.nodes.plant_node:main",
            "controller_node = eha_controller.controller_node:main",
            "load_node = eha_sim.nodes.load_node:main",
            "bag_recorder = eha_sim.nodes.recorder_node:main",
            "bag_player = eha_sim.nodes.player_node:main",
        ],
    },
)
