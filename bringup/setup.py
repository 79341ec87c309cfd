"""ament_python package forgeplus_bringup (builds with colcon and installs with pip)."""
from setuptools import find_packages, setup

PACKAGE = "forgeplus_bringup"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={PACKAGE: ["py.typed"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="forgeplus developers",
    maintainer_email="dev@forgeplus.dev",
    description="Plain-Python orchestration of the FORGE-plus node graph (instead of launch files).",
    license="Apache-2.0",
    entry_points={"console_scripts": ["graph = forgeplus_bringup.graph:main"]},
)
