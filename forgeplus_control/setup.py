"""ament_python package forgeplus_control (builds with colcon and installs with pip)."""
from setuptools import find_packages, setup

PACKAGE = "forgeplus_control"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={PACKAGE: ["py.typed", "data/checkpoints/*.pt", "data/checkpoints/*.json"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="forgeplus developers",
    maintainer_email="dev@forgeplus.dev",
    description="Fast layer of FORGE-plus (ROS-free core of the control node).",
    license="Apache-2.0",
    entry_points={"console_scripts": ["control_node = forgeplus_control.control_node:main"]},
)
