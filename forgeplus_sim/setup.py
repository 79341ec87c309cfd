"""ament_python package forgeplus_sim (builds with colcon and installs with pip)."""
from setuptools import find_packages, setup

PACKAGE = "forgeplus_sim"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={PACKAGE: ["py.typed", "data/*.yaml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="forgeplus developers",
    maintainer_email="dev@forgeplus.dev",
    description="MuJoCo world of FORGE-plus (ROS-free core of the sim node).",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "demo = forgeplus_sim.cli:main",
            "sim_node = forgeplus_sim.sim_node:main",
        ],
    },
)
