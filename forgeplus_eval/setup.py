"""ament_python package forgeplus_eval (builds with colcon and installs with pip)."""
from setuptools import find_packages, setup

PACKAGE = "forgeplus_eval"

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
    description="Evaluator of FORGE-plus: hidden F_break draws and breakage judgement.",
    license="Apache-2.0",
    entry_points={"console_scripts": ["evaluator_node = forgeplus_eval.evaluator_node:main", "sweep = forgeplus_eval.sweep:main",
                                      "gate = forgeplus_eval.gate:main", "composed = forgeplus_eval.composed:main"]},
)
