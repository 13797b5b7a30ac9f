"""Every public function and method documents each of its parameters (numpydoc).

The public API is the notebook namespace ``vfcert.__all__`` (python-control's
``docstrings_test.py`` does the same for ``control``). A dataclass's generated
``__init__`` is documented by the class's Parameters or Attributes section; an
inherited method by its base's docstring.
"""

import inspect
import re

import pytest

import vfcert

_SECTION = re.compile(r"^(\w[\w ]*)\n-{3,}$", re.M)


def _sections(doc):
    """Section title -> body of a numpydoc docstring."""
    doc = inspect.cleandoc(doc or "")
    heads = list(_SECTION.finditer(doc))
    return {m.group(1): doc[m.end():(heads[i + 1].start() if i + 1 < len(heads) else len(doc))]
            for i, m in enumerate(heads)}


def _documented(doc, titles=("Parameters",)):
    names = set()
    for title in titles:
        for line in _sections(doc).get(title, "").splitlines():
            m = re.match(r"^(\*{0,2}[A-Za-z_][\w, *]*?)\s*(:|$)", line)  # unindented: a parameter line
            if m:
                names |= {n.strip().lstrip("*") for n in m.group(1).split(",")}
    return names


def _callables():
    for name in vfcert.__all__:
        obj = getattr(vfcert, name)
        if inspect.isfunction(obj):
            yield name, obj, inspect.getdoc(obj)
        elif inspect.isclass(obj):
            for attr, v in vars(obj).items():
                f = v.__func__ if isinstance(v, (classmethod, staticmethod)) else v
                if not inspect.isfunction(f) or (attr.startswith("_") and attr != "__init__"):
                    continue
                if not f.__qualname__.startswith(obj.__name__ + "."):
                    continue  # an alias of a function documented where it lives
                if attr == "__init__":
                    doc = f.__doc__ if f.__doc__ and "Parameters" in f.__doc__ else obj.__doc__
                    yield f"{name}.__init__", f, doc
                else:
                    yield f"{name}.{attr}", f, inspect.getdoc(getattr(obj, attr))
            for base in obj.__mro__[1:]:  # inherited public methods are checked where they are defined
                if base.__module__.startswith("vfcert"):
                    for attr, v in vars(base).items():
                        if inspect.isfunction(v) and not attr.startswith("_") and attr not in vars(obj):
                            yield f"{base.__name__}.{attr}", v, inspect.getdoc(v)


CASES = sorted({(q, f) for q, f, _ in _callables()}, key=lambda c: c[0])
DOCS = {q: d for q, _, d in _callables()}


@pytest.mark.parametrize("qualname,func", CASES, ids=[c[0] for c in CASES])
def test_every_parameter_is_documented(qualname, func):
    params = [p for p in inspect.signature(func).parameters if p not in ("self", "cls")]
    titles = ("Parameters", "Attributes") if qualname.endswith("__init__") else ("Parameters",)
    missing = [p for p in params if p not in _documented(DOCS[qualname], titles)]
    assert not missing, f"{qualname}: parameters not documented: {missing}"


def test_the_check_sees_a_missing_parameter():
    def f(a, b):
        """Something.

        Parameters
        ----------
        a : int
        """
    assert _documented(f.__doc__) == {"a"}
    assert len(CASES) > 40  # the public API is really walked
