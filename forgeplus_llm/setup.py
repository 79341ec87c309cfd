"""ament_python package forgeplus_llm (builds with colcon and installs with pip)."""
from setuptools import find_packages, setup

PACKAGE = "forgeplus_llm"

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
    description="Slow layer of FORGE-plus: signature encoder, budget setter, recovery selector, LLM backends.",
    license="Apache-2.0",
    entry_points={"console_scripts": [
        "ask = forgeplus_llm.ask:main",
        "local_server = forgeplus_llm.local_server:main",
        "supervisor_node = forgeplus_llm.supervisor_node:main",
        "encoder_node = forgeplus_llm.encoder_node:main",
    ]},
)
