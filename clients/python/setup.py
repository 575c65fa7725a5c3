# For pip versions without PEP 517 support; the metadata lives in pyproject.toml.
# On Debian: /usr/bin/python3 -m pip install --user clients/python (or use PYTHONPATH=clients/python).
from setuptools import setup

setup(name="tissued_client", version="0.1.0", packages=["tissued_client"])
