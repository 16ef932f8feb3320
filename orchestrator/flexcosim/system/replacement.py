"""Bring your own component: put another FMU, or an in-process Python object, in place of a
component of a loaded system, checked against its connections before anything runs.

``replace_components(system, {"controller": "my_controller.fmu"})`` reads the FMUs'
variables and applies flexcosim.system.model.replace_component to each; an object with
``do_step(t, h)`` takes as its variables the replaced FMU's inputs and outputs that it has as
attributes (docs/cosimulation.md#bring-your-own-controller).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

from flexcosim.system.model import (
    ModelVariable,
    Replacement,
    System,
    SystemDefinitionError,
    replace_component,
)
from flexcosim.system.ssp import SspError, fmu_variables

#: what may replace a component: an FMU's path, or an object with do_step(t, h)
ComponentSource = str | os.PathLike[str] | object


def parse_replacement(text: str) -> tuple[str, str]:
    """``COMPONENT=PATH.fmu`` (the command line's ``--replace``) as (component, path)."""
    name, sep, path = text.partition("=")
    if not sep or not name or not path:
        raise SystemDefinitionError(f"--replace {text}: expected COMPONENT=PATH.fmu")
    return name, path


def replacement_mapping(texts: list[str]) -> dict[str, str]:
    """``--replace COMPONENT=PATH.fmu`` texts as {component: FMU path}; a component named
    twice is refused in one line."""
    mapping: dict[str, str] = {}
    for text in texts:
        name, path = parse_replacement(text)
        if name in mapping:
            raise SystemDefinitionError(f"--replace {text}: '{name}' is already replaced by "
                                        f"{mapping[name]}; give each component once")
        mapping[name] = path
    return mapping


def is_in_process(source: object) -> bool:
    """Whether ``source`` is an in-process component (an object with a ``do_step`` method)."""
    return not isinstance(source, str | os.PathLike) and callable(getattr(source, "do_step", None))


def in_process_interface(old: Mapping[str, ModelVariable], model: object) -> dict[str, ModelVariable]:
    """The variables of an in-process component: the replaced FMU's Real inputs and outputs
    that ``model`` has as attributes."""
    return {name: variable for name, variable in old.items()
            if variable.causality in ("input", "output") and variable.type == "Real"
            and hasattr(model, name)}


def component_variables(system: System, name: str) -> Mapping[str, ModelVariable]:
    """The variables of component ``name``: its in-process interface, else its FMU's."""
    component = system.components[name]
    if component.interface is not None:
        return component.interface
    return fmu_variables(component.fmu)


def _fmu_source(name: str, source: str | os.PathLike[str]) -> tuple[Path, Mapping[str, ModelVariable]]:
    path = Path(source)
    if path.suffix.lower() != ".fmu" or not path.is_file():
        raise SystemDefinitionError(f"replacing '{name}': {path} is not an FMU file (give a "
                                    "path to a .fmu, or an object with do_step(t, h))")
    try:
        return path, fmu_variables(path)
    except SspError as error:
        raise SystemDefinitionError(f"replacing '{name}': {error}") from None


def replace_components(system: System, replacements: Mapping[str, ComponentSource]
                       ) -> list[Replacement]:
    """Replace each named component of ``system`` by its FMU path or in-process object, in
    order; the first refusal raises SystemDefinitionError (one line) and leaves that
    component as it was."""
    done = []
    for name, source in replacements.items():
        if name not in system.components:
            raise SystemDefinitionError(f"replacing '{name}': the system has no component "
                                        f"'{name}' (components: {', '.join(system.components)})")
        old = component_variables(system, name)
        if is_in_process(source):
            done.append(replace_component(system, name, system.components[name].fmu, old,
                                          in_process_interface(old, source), source))
        elif isinstance(source, str | os.PathLike):
            path, new = _fmu_source(name, source)
            done.append(replace_component(system, name, path, old, new))
        else:
            raise SystemDefinitionError(f"replacing '{name}': {type(source).__name__} is neither "
                                        "an FMU path nor an object with do_step(t, h)")
    return done


def export_system(archive: str | os.PathLike[str], out: str | os.PathLike[str],
                  replacements: Mapping[str, str | os.PathLike[str]]) -> tuple[Path, list[Replacement]]:
    """Write the system of ``archive`` with its components replaced by FMUs as the .ssp
    archive ``out`` (the new FMUs inside, the kept parameter values bound), for other SSP
    tools to run; returns its path and the replacements. An in-process component cannot be
    written into an archive and is refused in one line."""
    # deferred: the reader and writer of archives only for an export
    from flexcosim.system.ssp import read_system, write_ssp

    out = Path(out)
    if out.suffix.lower() != ".ssp":
        raise SystemDefinitionError(f"--out {out}: give a file name ending in .ssp")
    if out.exists() and out.resolve() == Path(archive).resolve():
        raise SystemDefinitionError(f"--out {out}: is the archive read; give another file name")
    for name, source in replacements.items():
        if is_in_process(source):
            raise SystemDefinitionError(f"replacing '{name}': an in-process component cannot be "
                                        "written into an .ssp archive; give an FMU")
    system = read_system(archive)
    done = replace_components(system, replacements)
    return write_ssp(system, out), done
