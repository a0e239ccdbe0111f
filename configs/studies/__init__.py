"""The bundled design studies (labrig study); not yet installed with the wheel: the lead
lists it in pyproject.toml as labrig.configs.studies."""
