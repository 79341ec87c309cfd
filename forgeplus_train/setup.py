"""ament_python package forgeplus_train (builds with colcon and installs with pip)."""
from setuptools import find_packages, setup

PACKAGE = "forgeplus_train"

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
    description="Training of the learned skills of FORGE-plus: behaviour cloning with DAgger, soups, release heads.",
    license="Apache-2.0",
    entry_points={"console_scripts": ["train_all = forgeplus_train.train_all:main",
                                      "train_bc = forgeplus_train.train_bc:main",
                                      "soup = forgeplus_train.soup:main",
                                      "release_head = forgeplus_train.release_head:main"]},
)
