import importlib

import coach_core


def test_every_public_name_resolves_to_the_module_that_defines_it():
    # The package imports its modules on first use: the list of names and the map of their
    # modules must agree, and each name must be the module's own object.
    assert sorted(coach_core.__all__) == sorted(coach_core._MODULES)
    for name, module in coach_core._MODULES.items():
        defined = getattr(importlib.import_module(f"coach_core.{module}"), name)
        assert getattr(coach_core, name) is defined, name
    assert set(coach_core.__all__) <= set(dir(coach_core))
