"""Loading plugins by dotted name, as ``--plugin module:Name`` does."""

from __future__ import annotations

import importlib

from engine.errors import EngineError, InvalidValueError, PluginError


def load_plugin(spec: str, **config: object) -> object:
    """Import ``"package.module:Name"`` and return ``Name(**config)``.

    Raises :class:`InvalidValueError` naming the part that is wrong: the
    form of the spec, the module, the attribute, or a result without
    ``build(world)``.
    """
    module_name, sep, attr = spec.partition(":")
    if not sep or not module_name or not attr:
        raise InvalidValueError(f"plugin spec {spec!r} is not of the form 'package.module:Name'")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise InvalidValueError(f"plugin module {module_name!r} cannot be imported: {exc}") from None
    except Exception as exc:  # the module itself fails while it is imported (syntax error, raise at import)
        raise PluginError(f"plugin module {module_name!r} failed while importing: {type(exc).__name__}: {exc}") from exc
    try:
        factory = getattr(module, attr)
    except AttributeError:
        raise InvalidValueError(f"plugin module {module_name!r} has no attribute {attr!r}") from None
    try:
        plugin = factory(**config) if callable(factory) else factory
    except EngineError:
        raise
    except Exception as exc:
        raise PluginError(f"plugin {spec!r} could not be made: {type(exc).__name__}: {exc}") from exc
    if not callable(getattr(plugin, "build", None)):
        raise InvalidValueError(f"plugin {spec!r} has no build(world) method")
    return plugin
