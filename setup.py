"""ament_python set-up of ur5e_impulse_twin (also a plain pip install)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "ur5e_impulse_twin"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*", "bench"]),
    package_data={PACKAGE: ["py.typed"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", sorted(glob("config/*.yaml"))),
        *[(f"share/{PACKAGE}/{d}", sorted(glob(f"{d}/*"))) for d in sorted(glob("bags/*")) if not d.endswith(".md")],
    ],
    # As in every ament_python package: the run-time dependencies are declared
    # in package.xml (rosdep keys) and pinned for pip in requirements.txt, which
    # `make setup` installs; console scripts then need nothing else at start-up.
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="ur5e_impulse_twin maintainers",
    maintainer_email="maintainers@ur5e-impulse-twin.invalid",
    description="Digital twin of a UR5e doing light machining: the generalized impulse model.",
    license="Apache-2.0",
    python_requires=">=3.10",
    entry_points={
        "console_scripts": [
            "ur5e-twin = ur5e_impulse_twin.cli:main",
            "twin_node = ur5e_impulse_twin.ros.twin_node:main",
            "sim_node = ur5e_impulse_twin.ros.sim_node:main",
        ],
    },
)
