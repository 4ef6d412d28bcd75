"""Errors cross process boundaries intact: benchmark and data-generation workers raise them
in a child process, and the parent must unpickle them to print their one line."""

import importlib
import inspect
import pickle
import pkgutil

import miscgrasp_drake
from miscgrasp_drake.errors import InputValueError
from miscgrasp_drake.objects.assets import ObjectImportError


def _package_errors() -> list[type[BaseException]]:
    found = set()
    for info in pkgutil.walk_packages(miscgrasp_drake.__path__, "miscgrasp_drake."):
        try:
            module = importlib.import_module(info.name)
        except ImportError:  # an optional dependency (hardware drivers, OpenVINO)
            continue
        for _, cls in inspect.getmembers(module, inspect.isclass):
            if issubclass(cls, BaseException) and cls.__module__.startswith("miscgrasp_drake"):
                found.add(cls)
    return sorted(found, key=lambda c: (c.__module__, c.__name__))


def test_every_error_of_the_package_survives_pickling():
    errors = _package_errors()
    assert ObjectImportError in errors and len(errors) > 10
    for cls in errors:
        if cls is ObjectImportError:
            error = cls("objects/mug.obj", "no such file")
        elif "__init__" in cls.__dict__ and cls is not InputValueError:
            raise AssertionError(f"{cls.__name__} has its own __init__: add it to this test")
        else:
            error = cls("a message")
        back = pickle.loads(pickle.dumps(error))
        assert type(back) is cls and str(back) == str(error), cls


def test_error_fields_survive_pickling():
    back = pickle.loads(pickle.dumps(InputValueError("lr_max must be > 0", field="lr_max")))
    assert back.field == "lr_max" and str(back) == "lr_max must be > 0"
    back = pickle.loads(pickle.dumps(ObjectImportError("objects/mug.obj", "no such file")))
    assert (str(back.path), back.reason) == ("objects/mug.obj", "no such file")
