from setuptools import setup

PACKAGE = "handoff_executive"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=[PACKAGE],
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    description="ROS 2 node serving the /execute_handoff action: the whole handoff, executed.",
    license="Apache-2.0",
    entry_points={"console_scripts": ["handoff_executive = handoff_executive.node:main"]},
)
