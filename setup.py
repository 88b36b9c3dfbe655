"""ament_python package hwm_sim; also a plain pip-installable distribution."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "hwm_sim"

# The PyPI ROS 2 Jazzy wheels (Linux x86_64/aarch64 builds); on a full Jazzy install the
# same packages come from the distribution instead and colcon ignores this list.
_LINUX = '; sys_platform == "linux"'
ROS_DEPS = [
    "ros-jazzy-rclpy==7.1.6" + _LINUX,
    "ros-jazzy-rmw-fastrtps-cpp==8.4.3" + _LINUX,
    "ros-jazzy-common-interfaces==5.3.6" + _LINUX,
    "ros-jazzy-std-srvs==5.3.6" + _LINUX,
    "ros-jazzy-diagnostic-msgs==5.3.6" + _LINUX,
    "ros-jazzy-rosgraph-msgs==2.0.3" + _LINUX,
]

setup(
    name=PACKAGE,
    version="0.1.0",
    description="Washing-machine suspension simulator, rig bridge and sim-to-real gap diagnosis on ROS 2 Jazzy",
    packages=find_packages(include=["hwm_sim", "hwm_sim.*", "hwm_msgs_py", "hwm_msgs_py.*", "hwm_bridge",
                                    "hwm_bridge.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        ("share/" + PACKAGE + "/config", glob("config/*.yaml")),
        ("share/" + PACKAGE + "/launch", glob("launch/*.py")),
        ("share/" + PACKAGE + "/urdf", glob("urdf/*.urdf")),
        ("share/" + PACKAGE + "/layouts", glob("layouts/*")),
        ("share/" + PACKAGE + "/rosdep", glob("rosdep/*.yaml")),
    ],
    package_data={"hwm_sim": ["data/*.yaml"]},
    python_requires=">=3.10",
    install_requires=[
        "numpy>=1.24",
        "scipy>=1.10",
        "numba>=0.59",
        "setuptools",      # numba's pycc compiles the ahead-of-time kernels with setuptools' distutils
        "pyyaml>=6",
        "matplotlib>=3.7",
        "rosbags>=0.11",
        "backports.zstd>=1.0; python_version < '3.14'",   # MCAP chunk compression (compression.zstd from 3.14)
        "mcap>=1.1",
        "mcap-ros2-support>=0.5",
        "tqdm>=4.60",
        "pandas>=2.0",
        "threadpoolctl>=3.5",   # 3.5 is the first to find the scipy-openblas that numpy and scipy wheels bundle
        *ROS_DEPS,
    ],
    extras_require={
        "test": ["pytest>=7", "hypothesis>=6", "colcon-core>=0.21", "colcon-ros>=0.5", "npTDMS>=1.7",
                 "distributed>=2023.1", "ruff>=0.6", "mypy>=1.10", "types-PyYAML", "urdf-parser-py>=0.0.4",
                 "pyarrow>=14"],
        "import": ["npTDMS>=1.7"],
        "parquet": ["pyarrow>=14"],
        "dask": ["distributed>=2023.1"],
    },
    zip_safe=True,
    entry_points={
        "console_scripts": [
            "hwm = hwm_sim.cli:main",
            "sim_node = hwm_bridge.sim_node:main",
            "sensor_bridge = hwm_bridge.sensor_bridge:main",
            "control_node = hwm_bridge.control_node:main",
            "recorder = hwm_bridge.recorder:main",
            "player = hwm_bridge.player:main",
        ],
        # damper controllers for control_node; a lab adds its own in its own package
        "hwm_sim.controllers": [
            "passive = hwm_sim.core.control.passive:Passive",
            "skyhook_onoff = hwm_sim.core.control.skyhook:OnOffSkyhook",
            "skyhook_continuous = hwm_sim.core.control.clipped:ClippedSkyhook",
            "groundhook = hwm_sim.core.control.clipped:Groundhook",
            "speed_scheduled = hwm_sim.core.control.scheduled:SpeedScheduled",
            "lqr_clipped = hwm_sim.core.control.lqr:ClippedLQR",
            "adaptive_scheduled = hwm_sim.core.control.adaptive:AdaptiveScheduled",
        ],
        # candidate unmodelled effects for `hwm diagnose`; a lab adds its own the same way
        "hwm_sim.effects": [
            "drum_gyroscopic = hwm_sim.apps.diagnosis.effects.builtin:DrumGyroscopic",
            "door_gasket = hwm_sim.apps.diagnosis.effects.builtin:DoorGasket",
            "cabinet_compliance = hwm_sim.apps.diagnosis.effects.builtin:CabinetCompliance",
            "spring_nonlinearity = hwm_sim.apps.diagnosis.effects.builtin:SpringNonlinearity",
            "damper_drift = hwm_sim.apps.diagnosis.effects.builtin:DamperDrift",
            "unbalance_error = hwm_sim.apps.diagnosis.effects.builtin:UnbalanceDeviation",
            "sensor_dynamics = hwm_sim.apps.diagnosis.effects.builtin:SensorDynamics",
            "geometry_error = hwm_sim.apps.diagnosis.effects.builtin:GeometryDeviation",
            "mass_error = hwm_sim.apps.diagnosis.effects.builtin:MassDeviation",
            "damper_bushing = hwm_sim.apps.diagnosis.effects.builtin:DamperBushing",
        ],
    },
)
