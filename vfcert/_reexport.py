"""Packages that were modules: every name the module had still resolves on the package (PEP 562)."""

__all__ = ["names_of"]


def names_of(module_name, package_name):
    """A module ``__getattr__`` for package ``package_name`` that resolves a name in ``module_name``, its entry point.

    Used by the packages that had the name of a module before the tree was arranged by topic
    (``vfcert.certify.design`` was ``design.py``): code that imported a name, public or not, from the
    module still runs.
    """
    def __getattr__(name):
        import importlib
        try:
            return getattr(importlib.import_module(module_name), name)
        except AttributeError:
            raise AttributeError(f"module {package_name!r} has no attribute {name!r}") from None
    return __getattr__
