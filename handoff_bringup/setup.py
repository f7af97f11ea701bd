from setuptools import setup

PACKAGE = "handoff_bringup"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=[PACKAGE],
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/launch", ["launch/handoff.launch.py"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    description="Brings the handoff graph up, records it to MCAP, replays bags.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "bringup = handoff_bringup.bringup:main",
            "demo = handoff_bringup.demo:console",
            "handoff_demo = handoff_bringup.handoff_demo:console",
            "recorder = handoff_bringup.recorder:main",
            "replay = handoff_bringup.replay:main",
        ]
    },
)
