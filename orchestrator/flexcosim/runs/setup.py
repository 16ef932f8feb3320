"""What every batch needs before it runs: its one-line error and the components' roles."""

from __future__ import annotations

from dataclasses import dataclass

from flexcosim.system.model import System
from flexcosim.system.ssp import fmu_variables

#: The plant signals every run stores (the step-size study compares them with its reference).
STORED_PLANT_SIGNALS = ("theta", "dtheta", "tip_deflection")


class SetupError(ValueError):
    """A study, sweep or map that cannot be set up: the message is one line for the command line."""


# -- roles -------------------------------------------------------------------------------------
#: The outputs that identify each role's FMU when no component has the role's name.
ROLE_SIGNATURES = {"plant": ("theta", "tau_applied"), "controller": ("u", "e"),
                   "reference": ("r",)}


@dataclass(frozen=True)
class Roles:
    """Which component is the plant, the controller and the reference of a system."""

    plant: str = "plant"
    controller: str = "controller"
    reference: str = "reference"

    @classmethod
    def for_system(cls, system: System, **given: str | None) -> Roles:
        """The roles in ``system``: each given name (which must exist), else the component of
        the role's name, else the one component whose FMU has the role's outputs."""

        names = {}
        for role, signature in ROLE_SIGNATURES.items():
            name = given.get(role)
            if name is not None:
                if name not in system.components:
                    raise SetupError(f"--{role} {name}: the system has no component '{name}' "
                                     f"(components: {', '.join(system.components)})")
            elif role in system.components:
                name = role
            else:
                found = [n for n, c in system.components.items()
                         if set(signature) <= {v.name for v in fmu_variables(c.fmu).values()
                                               if v.causality == "output"}]
                if len(found) != 1:
                    raise SetupError(f"no component plays the {role}: name it with --{role} "
                                     f"(components: {', '.join(system.components)})")
                name = found[0]
            names[role] = name
        return cls(**names)

    def recorded(self) -> list[str]:
        """The columns every run records, in this system's component names."""
        p, c, r = self.plant, self.controller, self.reference
        return [f"{r}.r", f"{p}.theta", f"{p}.dtheta", f"{p}.tip_deflection",
                f"{p}.tau_applied", f"{p}.Omega", f"{c}.u", f"{c}.e", f"{c}.Omega_hat",
                f"{c}.theta_hat"]

    def stored(self) -> list[str]:
        """The columns stored in runs/<key>.npz (with ``time``)."""
        return [f"{self.plant}.{name}" for name in STORED_PLANT_SIGNALS]
