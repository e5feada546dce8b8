"""The package layout pyproject.toml cannot state: the design's top-level folders app/,
controller/ and sims/ install as subpackages of ``sloshless`` (the project's name), beside the
API in sloshless/. Everything else is in pyproject.toml."""

from setuptools import find_namespace_packages, setup

FOLDERS = ("app", "controller", "sims")

packages = ["sloshless"]
package_dir = {"sloshless": "sloshless"}
for folder in FOLDERS:
    package_dir[f"sloshless.{folder}"] = folder
    packages += [f"sloshless.{name}" for name in
                 find_namespace_packages(include=[folder, f"{folder}.*"])
                 if "__pycache__" not in name]

setup(packages=packages, package_dir=package_dir)
