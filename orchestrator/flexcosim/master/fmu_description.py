"""What a run needs of an FMU's modelDescription.xml, read once by FMPy and kept in the cache.

FMPy's reader stays the one reader of model descriptions; this module copies the part the
master uses (identity, co-simulation capabilities, variables, output dependencies, units) into
small plain objects with FMPy's attribute names, and stores them as JSON in the cache folder
(flexcosim.cache, ``description/``: no code runs on loading it, a damaged entry is read anew)
under the FMU's content hash. A later process reads
the copy without importing FMPy, lxml or numpy, which is most of a short run's start
(docs/cosimulation.md, "Start-up"). A changed FMU has another hash, hence another entry.
"""

from __future__ import annotations

from dataclasses import astuple, dataclass, field, fields
from pathlib import Path

from flexcosim.cache import cache_folder, load_entry, store_entry
from flexcosim.fmi_versions import master_type
from flexcosim.system.model import enumeration_items

#: Bumped when the objects below change, so that older cache entries are not read (3: JSON).
FORMAT = 3


@dataclass(frozen=True)
class Variable:
    """A model variable with FMPy's ScalarVariable attribute names (what the master reads)."""

    name: str
    valueReference: int
    type: str
    causality: str
    variability: str
    initial: str | None = None
    start: str | None = None
    min: str | None = None
    max: str | None = None
    unit: str | None = None
    description: str | None = None
    items: tuple[tuple[str, int], ...] = ()  # an Enumeration's (name, value) items


@dataclass(frozen=True)
class Unknown:
    """An output and the variables it depends on (None: all), as FMPy's Unknown."""

    variable: Variable
    dependencies: tuple[Variable, ...] | None = None


@dataclass(frozen=True)
class CoSimulation:
    modelIdentifier: str
    canGetAndSetFMUstate: bool = False
    canSerializeFMUstate: bool = False
    canHandleVariableCommunicationStepSize: bool = False
    canInterpolateInputs: bool = False  # FMI 2.0 only (the master's input derivatives)
    maxOutputDerivativeOrder: int = 0


@dataclass(frozen=True)
class BaseUnit:
    kg: int = 0
    m: int = 0
    s: int = 0
    A: int = 0
    K: int = 0
    mol: int = 0
    cd: int = 0
    rad: int = 0
    factor: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True)
class Unit:
    name: str
    baseUnit: BaseUnit | None = None


@dataclass(frozen=True)
class FmuDescription:
    """The model description as the master uses it (FMPy's ModelDescription names)."""

    fmiVersion: str
    modelName: str
    guid: str
    coSimulation: CoSimulation | None
    modelVariables: tuple[Variable, ...] = ()
    outputs: tuple[Unknown, ...] = ()
    unitDefinitions: tuple[Unit, ...] = field(default=())


def _variable(variable: object) -> Variable:
    def text(name: str) -> str | None:
        value = getattr(variable, name, None)
        return None if value is None else str(value)

    return Variable(variable.name, int(variable.valueReference), master_type(variable.type),
                    variable.causality, variable.variability, text("initial"), text("start"),
                    text("min"), text("max"), text("unit"), text("description"),
                    enumeration_items(variable))


def from_fmpy(md: object) -> FmuDescription:
    """The copy of FMPy's ModelDescription ``md``."""
    variables = {id(v): _variable(v) for v in md.modelVariables}
    outputs = tuple(Unknown(variables[id(u.variable)], None if u.dependencies is None
                            else tuple(variables[id(d)] for d in u.dependencies))
                    for u in md.outputs)
    cs = md.coSimulation
    co_simulation = None if cs is None else CoSimulation(
        cs.modelIdentifier, bool(cs.canGetAndSetFMUstate), bool(cs.canSerializeFMUstate),
        bool(cs.canHandleVariableCommunicationStepSize), bool(getattr(cs, "canInterpolateInputs", False)),
        int(getattr(cs, "maxOutputDerivativeOrder", 0) or 0))
    units = tuple(Unit(u.name, None if u.baseUnit is None else BaseUnit(**{
        name: getattr(u.baseUnit, name) for name in BaseUnit.__dataclass_fields__}))
        for u in md.unitDefinitions)
    return FmuDescription(md.fmiVersion, md.modelName, md.guid, co_simulation,
                          tuple(variables.values()), outputs, units)


def cached_description(folder: Path, digest: str) -> FmuDescription:
    """The description of the FMU extracted in ``folder`` whose content hash is ``digest``:
    from the cache, else read by FMPy (schema-checked, as FMPy reads) and stored."""
    entry = cache_folder("description") / f"{digest}-v{FORMAT}.json"
    description = load_entry(entry, decoded)
    if description is None:
        description = read_description(folder)
        store_entry(entry, encoded(description))
    return description


def _fields(kind: type, value: object) -> list:
    """The fields of a ``kind`` written as a list by ``encoded`` (their number checked)."""
    if not isinstance(value, list) or len(value) != _FIELD_COUNTS[kind]:
        raise ValueError(f"{kind.__name__}: {_FIELD_COUNTS[kind]} fields expected")
    return value


_FIELD_COUNTS = {kind: len(fields(kind)) for kind in (Variable, CoSimulation, BaseUnit)}
_VARIABLE_FIELDS = tuple(f.name for f in fields(Variable))


def encoded(md: FmuDescription) -> dict:
    """The description as JSON values: each variable a list of its fields; an output names
    its variable and dependencies by their index among the variables."""
    index = {id(v): i for i, v in enumerate(md.modelVariables)}
    return {"fmiVersion": md.fmiVersion, "modelName": md.modelName, "guid": md.guid,
            "coSimulation": None if md.coSimulation is None else list(astuple(md.coSimulation)),
            "modelVariables": [list(astuple(v)) for v in md.modelVariables],
            "outputs": [[index[id(u.variable)], None if u.dependencies is None
                         else [index[id(d)] for d in u.dependencies]] for u in md.outputs],
            "unitDefinitions": [[u.name, None if u.baseUnit is None else list(astuple(u.baseUnit))]
                                for u in md.unitDefinitions]}


def _variable_of(value: object) -> Variable:
    *head, items = _fields(Variable, value)
    if type(head[0]) is not str or type(head[1]) is not int:
        raise TypeError("a variable's name or value reference is not of its type")
    variable = object.__new__(Variable)  # as unpickling builds it: a frozen __init__ costs 3 x
    variable.__dict__.update(zip(_VARIABLE_FIELDS, (*head, tuple(
        (str(name), int(number)) for name, number in items))))
    return variable


def decoded(value: dict) -> FmuDescription:
    """``encoded``'s inverse (shared variables shared again); TypeError, ValueError, KeyError
    or IndexError if anything is not as written (a damaged entry)."""
    variables = tuple(_variable_of(v) for v in value["modelVariables"])
    outputs = tuple(Unknown(variables[i], None if d is None else tuple(variables[k] for k in d))
                    for i, d in value["outputs"])
    cs = value["coSimulation"]
    units = tuple(Unit(str(name), None if base is None else BaseUnit(*_fields(BaseUnit, base)))
                  for name, base in value["unitDefinitions"])
    return FmuDescription(str(value["fmiVersion"]), str(value["modelName"]), str(value["guid"]),
                          None if cs is None else CoSimulation(*_fields(CoSimulation, cs)),
                          variables, outputs, units)


def read_description(folder: Path) -> FmuDescription:
    """The description of an extracted FMU read now by FMPy (no cache)."""
    from fmpy import read_model_description  # FMPy (and numpy) only on a cache miss

    return from_fmpy(read_model_description(str(folder / "modelDescription.xml")))
