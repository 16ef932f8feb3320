"""SSP 1.0 reading, writing and validation (flexcosim.system.ssp).

The systems here use the plant FMU only (two instances, plant_a.theta -> plant_b.tau), so the
tests run before the controller and reference FMUs exist. The written archives are checked by
three independent parties: the SSP 1.0 schemas, FMPy's SSD reader, and libcosim, which must
load the archive, apply its parameter sets and run.
"""

from __future__ import annotations

import os
import re
import shutil
import zipfile
from pathlib import Path

import pytest
from lxml import etree

from flexcosim.system import ssp
from flexcosim.system.model import System, SystemDefinitionError

SSD_NS = ssp.SSD_NS
SSV_NS = ssp.SSV_NS


# --------------------------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------------------------

@pytest.fixture()
def cache_dir(tmp_path: Path) -> Path:
    """Archives are extracted here, not into the user's cache."""
    return tmp_path / "cache"


def duo(plant_fmu: Path) -> System:
    """Two plants in a loop-free chain, with parameters of each type and a multi-rate part."""
    system = System("duo")
    system.add_component("plant_a", plant_fmu, {"theta0": 0.3, "n_modes": 3, "d_cos": 0})
    system.add_component("plant_b", plant_fmu, {"theta0": -0.2}, step_multiple=5)
    system.connect("plant_a.theta", "plant_b.tau")
    system.start_time, system.stop_time, system.step_size = 0.0, 2.0, 1e-3
    return system


def summary(system: System) -> tuple:
    """What a round trip must keep (FMU paths differ: archives are extracted elsewhere)."""
    return (system.name, system.start_time, system.stop_time, system.step_size,
            [(c.name, c.fmu.name, c.parameters, c.step_multiple)
             for c in system.components.values()],
            system.connections)


HANDMADE_SSD = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription version="1.0" name="handmade"
    xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
    xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"
    xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations"
    xmlns:fc="http://flexcosim.org/SSP/Annotations">
  <ssd:System name="handmade">
    <ssd:ParameterBindings>
      <ssd:ParameterBinding prefix="plant_b.">
        <ssd:ParameterValues>
          <ssv:ParameterSet version="1.0" name="default">
            <ssv:Parameters>
              <ssv:Parameter name="theta0"><ssv:Real value="0.4"/></ssv:Parameter>
            </ssv:Parameters>
          </ssv:ParameterSet>
        </ssd:ParameterValues>
      </ssd:ParameterBinding>
      <ssd:ParameterBinding>
        <ssd:ParameterValues>
          <ssv:ParameterSet version="1.0" name="default">
            <ssv:Parameters>
              <ssv:Parameter name="plant_a.dtheta0"><ssv:Real value="0"/></ssv:Parameter>
            </ssv:Parameters>
          </ssv:ParameterSet>
        </ssd:ParameterValues>
      </ssd:ParameterBinding>
    </ssd:ParameterBindings>
    <ssd:Elements>
      <ssd:Component name="plant_a" type="application/x-fmu-sharedlibrary"
          source="resources/FlexibleLinkPlant.fmu">
        <ssd:Connectors>
          <ssd:Connector name="theta" kind="output"><ssc:Real/></ssd:Connector>
        </ssd:Connectors>
        <ssd:ParameterBindings>
          <ssd:ParameterBinding>
            <ssd:ParameterValues>
              <ssv:ParameterSet version="1.0" name="default">
                <ssv:Parameters>
                  <ssv:Parameter name="theta0"><ssv:Real value="0.1"/></ssv:Parameter>
                  <ssv:Parameter name="n_modes"><ssv:Integer value="3"/></ssv:Parameter>
                </ssv:Parameters>
              </ssv:ParameterSet>
            </ssd:ParameterValues>
          </ssd:ParameterBinding>
          <ssd:ParameterBinding source="resources/example1-plant.ssv"/>
        </ssd:ParameterBindings>
      </ssd:Component>
      <ssd:Component name="plant_b" source="resources/FlexibleLinkPlant.fmu">
        <ssd:Connectors>
          <ssd:Connector name="tau" kind="input"><ssc:Real/></ssd:Connector>
        </ssd:Connectors>
        <ssd:ParameterBindings>
          <ssd:ParameterBinding>
            <ssd:ParameterValues>
              <ssv:ParameterSet version="1.0" name="default">
                <ssv:Parameters>
                  <ssv:Parameter name="theta0"><ssv:Real value="0.5"/></ssv:Parameter>
                </ssv:Parameters>
              </ssv:ParameterSet>
            </ssd:ParameterValues>
          </ssd:ParameterBinding>
        </ssd:ParameterBindings>
        <ssd:Annotations>
          <ssc:Annotation type="org.flexcosim.multirate"><fc:StepMultiple value="5"/></ssc:Annotation>
        </ssd:Annotations>
      </ssd:Component>
    </ssd:Elements>
    <ssd:Connections>
      <ssd:Connection startElement="plant_a" startConnector="theta" endElement="plant_b" endConnector="tau"/>
    </ssd:Connections>
  </ssd:System>
  <ssd:DefaultExperiment startTime="0.5" stopTime="2.5">
    <ssd:Annotations>
      <ssc:Annotation type="com.opensimulationplatform">
        <osp:FixedStepAlgorithm baseStepSize="0.002" numWorkerThreads="0"/>
      </ssc:Annotation>
    </ssd:Annotations>
  </ssd:DefaultExperiment>
</ssd:SystemStructureDescription>
"""

PLANT_SSV = """<?xml version="1.0" encoding="UTF-8"?>
<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"
    version="1.0" name="default">
  <ssv:Parameters>
    <ssv:Parameter name="theta0"><ssv:Real value="0.2"/></ssv:Parameter>
    <ssv:Parameter name="d_cos"><ssv:Real value="0.0"/></ssv:Parameter>
  </ssv:Parameters>
</ssv:ParameterSet>
"""


def unpacked(folder: Path, plant_fmu: Path, ssd: str = HANDMADE_SSD, ssv: str = PLANT_SSV,
             fmu: bool = True) -> Path:
    """An unpacked SSP folder holding ``ssd``, the plant FMU and the plant's .ssv."""
    (folder / "resources").mkdir(parents=True)
    (folder / "SystemStructure.ssd").write_text(ssd)
    (folder / "resources" / "example1-plant.ssv").write_text(ssv)
    if fmu:
        shutil.copy(plant_fmu, folder / "resources" / "FlexibleLinkPlant.fmu")
    return folder


def pack(folder: Path, archive: Path) -> Path:
    """Zip an unpacked SSP folder into an .ssp archive."""
    with zipfile.ZipFile(archive, "w") as zf:
        for path in sorted(folder.rglob("*")):
            if path.is_file():
                zf.write(path, path.relative_to(folder).as_posix())
    return archive


def line_of(text: str, fragment: str) -> int:
    """1-based number of the first line of ``text`` containing ``fragment``."""
    return next(i for i, line in enumerate(text.splitlines(), 1) if fragment in line)


def handmade_error(tmp_path: Path, plant_fmu: Path, cache_dir: Path, ssd: str = HANDMADE_SSD,
                   ssv: str = PLANT_SSV, fmu: bool = True) -> str:
    """The one-line message read_system gives for a broken archive made of ``ssd``/``ssv``."""
    archive = pack(unpacked(tmp_path / "src", plant_fmu, ssd, ssv, fmu), tmp_path / "example1.ssp")
    with pytest.raises(ssp.SspError) as caught:
        ssp.read_system(archive, cache_dir=cache_dir)
    message = str(caught.value)
    assert "\n" not in message
    assert isinstance(caught.value, SystemDefinitionError)
    return message


# --------------------------------------------------------------------------------------------
# Round trips
# --------------------------------------------------------------------------------------------

@pytest.mark.parametrize("parameter_sets", ["ssv", "inline"])
def test_ssp_round_trip(tmp_path: Path, plant_fmu: Path, cache_dir: Path,
                        parameter_sets: str) -> None:
    system = duo(plant_fmu)
    archive = ssp.write_ssp(system, tmp_path / "duo.ssp", parameter_sets=parameter_sets)
    names = zipfile.ZipFile(archive).namelist()
    assert names[0] == "SystemStructure.ssd"
    assert "resources/FlexibleLinkPlant.fmu" in names  # one copy for both instances
    assert any(n.endswith(".ssv") for n in names) == (parameter_sets == "ssv")

    back = ssp.read_system(archive, cache_dir=cache_dir)
    expected = duo(plant_fmu)
    expected.components["plant_a"].parameters["d_cos"] = 0.0  # a Real variable: int -> float
    assert summary(back) == summary(expected)
    assert isinstance(back.components["plant_a"].parameters["n_modes"], int)
    assert back.source == archive
    for component in back.components.values():
        assert component.fmu.is_file() and cache_dir in component.fmu.parents
    assert summary(system) == summary(duo(plant_fmu))  # writing leaves the system unchanged


def test_ssd_round_trip_as_file_and_folder(tmp_path: Path, plant_fmu: Path) -> None:
    system = duo(plant_fmu)
    ssd = ssp.write_ssd(system, tmp_path / "sys" / "SystemStructure.ssd")
    source = etree.parse(str(ssd)).find(f".//{{{SSD_NS}}}Component").get("source")
    assert not os.path.isabs(source)  # relative to the .ssd's folder
    from_file = ssp.read_system(ssd)
    from_folder = ssp.read_system(ssd.parent)
    assert summary(from_file) == summary(from_folder)
    assert from_file.components["plant_a"].fmu.resolve() == plant_fmu.resolve()
    assert from_file.components["plant_b"].parameters == {"theta0": -0.2}


def test_archive_is_extracted_once_and_written_reproducibly(tmp_path: Path, plant_fmu: Path,
                                                            cache_dir: Path) -> None:
    first = ssp.write_ssp(duo(plant_fmu), tmp_path / "a.ssp").read_bytes()
    second = ssp.write_ssp(duo(plant_fmu), tmp_path / "b.ssp").read_bytes()
    assert first == second
    a = ssp.read_system(tmp_path / "a.ssp", cache_dir=cache_dir).components["plant_a"].fmu
    stamp = a.stat().st_mtime_ns
    again = ssp.read_system(tmp_path / "a.ssp", cache_dir=cache_dir).components["plant_a"].fmu
    assert again == a and again.stat().st_mtime_ns == stamp
    assert len([p for p in cache_dir.iterdir() if not p.name.startswith(".")]) == 1


# --------------------------------------------------------------------------------------------
# What the written files look like to the schemas and to other tools
# --------------------------------------------------------------------------------------------

def test_written_files_are_valid_ssp_and_fmpy_reads_them(tmp_path: Path, plant_fmu: Path) -> None:
    from fmpy.ssp.ssd import read_ssd

    schema_dir = ssp.xmltools._schema_dir()
    ssd_schema = etree.XMLSchema(etree.parse(str(schema_dir / "SystemStructureDescription.xsd")))
    ssv_schema = etree.XMLSchema(etree.parse(str(schema_dir / "SystemStructureParameterValues.xsd")))
    for parameter_sets in ("ssv", "inline"):
        archive = ssp.write_ssp(duo(plant_fmu), tmp_path / f"{parameter_sets}.ssp",
                                parameter_sets=parameter_sets, parameter_set_name="example1")
        with zipfile.ZipFile(archive) as zf:
            root = etree.fromstring(zf.read("SystemStructure.ssd"))
            assert ssd_schema.validate(root), ssd_schema.error_log
            sets = [etree.fromstring(zf.read(n)) for n in zf.namelist() if n.endswith(".ssv")]
        sets += root.findall(f".//{{{SSV_NS}}}ParameterSet")
        assert len(sets) == 2
        for parameter_set in sets:
            assert ssv_schema.validate(parameter_set), ssv_schema.error_log
            assert parameter_set.get("name") == "example1"  # one name for every component
        # the OSP step in the form libcosim reads, and the multi-rate annotation
        osp = f"{{{ssp.OSP_NAMESPACE}}}"
        assert root.find(f".//{osp}Algorithm/{osp}FixedStepAlgorithm").get("baseStepSize") == "0.001"
        assert root.find(f".//{{{ssp.FLEXCOSIM_NAMESPACE}}}StepMultiple").get("value") == "5"

        description = read_ssd(str(archive), validate=True)
        plant_a = description.system.elements[0]
        assert plant_a.name == "plant_a"
        values = {p.name: (p.type, p.value) for b in plant_a.parameterBindings
                  for s in b.parameterValues for p in s.parameters}
        assert values == {"theta0": ("Real", "0.3"), "n_modes": ("Integer", "3"),
                          "d_cos": ("Real", "0.0")}
        assert [(c.startElement, c.startConnector, c.endElement, c.endConnector)
                for c in description.system.connections] == [("plant_a", "theta", "plant_b", "tau")]


def test_connectors_carry_the_fmus_units(tmp_path: Path, plant_fmu: Path) -> None:
    """Each Real connector declares its variable's unit, and ssd:Units defines it with the SI
    base-unit exponents of the FMU's UnitDefinitions (theta: rad, tau: N.m)."""
    archive = ssp.write_ssp(duo(plant_fmu), tmp_path / "units.ssp")
    with zipfile.ZipFile(archive) as zf:
        root = etree.fromstring(zf.read("SystemStructure.ssd"))
    ssd, ssc = f"{{{ssp.SSD_NS}}}", f"{{{ssp.SSC_NS}}}"
    units = {c.get("name"): c.find(f"{ssc}Real").get("unit") for c in root.iter(f"{ssd}Connector")}
    assert units == {"theta": "rad", "tau": "N.m"}
    defined = {u.get("name"): dict(u.find(f"{ssc}BaseUnit").attrib)
               for u in root.find(f"{ssd}Units")}
    assert defined == {"rad": {"rad": "1"}, "N.m": {"kg": "1", "m": "2", "s": "-2"}}


@pytest.mark.parametrize("parameter_sets", ["ssv", "inline"])
def test_libcosim_loads_the_archive_and_applies_its_parameters(tmp_path: Path, plant_fmu: Path,
                                                               parameter_sets: str) -> None:
    pytest.importorskip("libcosimpy")
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)
    archive = ssp.write_ssp(duo(plant_fmu), tmp_path / "duo.ssp", parameter_sets=parameter_sets)
    execution = CosimExecution.from_ssp_file(str(archive))  # no step given: the OSP annotation
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    index = {n: execution.slave_index_from_instance_name(n) for n in ("plant_a", "plant_b")}
    refs = {n: {v.name.decode(): v.reference for v in execution.slave_variables(i)}
            for n, i in index.items()}

    def real(component: str, variable: str) -> float:
        return observer.last_real_values(index[component], [refs[component][variable]])[0]

    assert execution.step(1)
    assert execution.status().current_time == 1_000_000  # ns: baseStepSize 0.001 was used
    assert real("plant_a", "theta0") == 0.3
    assert real("plant_a", "theta") == pytest.approx(0.3, abs=2e-3)  # 0.3 + 1 ms * dtheta0
    assert observer.last_integer_values(index["plant_a"], [refs["plant_a"]["n_modes"]]) == [3]
    assert real("plant_b", "tau") == pytest.approx(0.3)  # plant_a.theta at t=0, connected
    assert execution.step(4)
    # plant_b runs every 5 base steps (osp:StepSizeHint), so it has now done one 5 ms step
    assert real("plant_b", "theta0") == -0.2
    assert real("plant_b", "theta") == pytest.approx(-0.2 + 0.005, abs=1e-3)


# --------------------------------------------------------------------------------------------
# Reading files written by hand (or by other tools)
# --------------------------------------------------------------------------------------------

def test_inline_ssv_system_level_and_prefixed_bindings(tmp_path: Path, plant_fmu: Path,
                                                       cache_dir: Path) -> None:
    folder = unpacked(tmp_path / "src", plant_fmu)
    for source in (folder, pack(folder, tmp_path / "handmade.ssp")):
        system = ssp.read_system(source, cache_dir=cache_dir)
        # inline 0.1 is overridden by the later .ssv binding (0.2); the system level
        # (plant_a.dtheta0, and prefix="plant_b." theta0=0.4) overrides the components'
        assert system.components["plant_a"].parameters == {
            "theta0": 0.2, "n_modes": 3, "d_cos": 0.0, "dtheta0": 0.0}
        assert system.components["plant_b"].parameters == {"theta0": 0.4}
        assert system.name == "handmade"


def test_parameter_set_selection_and_unchecked_types(tmp_path: Path, plant_fmu: Path) -> None:
    folder = unpacked(tmp_path / "src", plant_fmu)
    system = ssp.read_system(folder, parameter_set="scenario-b")  # no set of that name
    assert all(not c.parameters for c in system.components.values())
    # without the FMU check, every SSP value type is read as it is written
    text = HANDMADE_SSD.replace(
        '<ssv:Parameter name="n_modes"><ssv:Integer value="3"/></ssv:Parameter>',
        '<ssv:Parameter name="flag"><ssv:Boolean value="true"/></ssv:Parameter>'
        '<ssv:Parameter name="label"><ssv:String value="x y"/></ssv:Parameter>')
    system = ssp.read_system(unpacked(tmp_path / "types", plant_fmu, text), check_fmus=False)
    assert system.components["plant_a"].parameters == {
        "theta0": 0.2, "flag": True, "label": "x y", "d_cos": 0.0, "dtheta0": 0.0}
    with pytest.raises(ssp.SspError, match="has no variable 'flag'"):
        ssp.validate_ssp(tmp_path / "types")
    ssp.validate_ssp(folder)


def test_default_experiment_and_step_annotations(tmp_path: Path, plant_fmu: Path) -> None:
    system = ssp.read_system(unpacked(tmp_path / "direct", plant_fmu))
    assert (system.start_time, system.stop_time, system.step_size) == (0.5, 2.5, 0.002)
    assert system.components["plant_b"].step_multiple == 5
    assert system.components["plant_a"].step_multiple == 1

    # libcosim's form (osp:Algorithm around the algorithm), and the OSP step-size hint alone
    wrapped = HANDMADE_SSD.replace(
        '<osp:FixedStepAlgorithm baseStepSize="0.002" numWorkerThreads="0"/>',
        '<osp:Algorithm><osp:FixedStepAlgorithm baseStepSize="0.004"/></osp:Algorithm>'
    ).replace('type="org.flexcosim.multirate"><fc:StepMultiple value="5"/>',
              'type="com.opensimulationplatform"><osp:StepSizeHint value="0.012"/>')
    system = ssp.read_system(unpacked(tmp_path / "wrapped", plant_fmu, wrapped))
    assert system.step_size == 0.004
    assert system.components["plant_b"].step_multiple == 3

    bare = re.sub(r"<ssd:DefaultExperiment.*</ssd:DefaultExperiment>", "", HANDMADE_SSD,
                  flags=re.S)
    system = ssp.read_system(unpacked(tmp_path / "bare", plant_fmu, bare))
    assert (system.start_time, system.stop_time, system.step_size) == (0.0, None, None)


def test_bad_multirate_annotation_names_the_line(tmp_path: Path, plant_fmu: Path,
                                                 cache_dir: Path) -> None:
    text = HANDMADE_SSD.replace('<fc:StepMultiple value="5"/>', '<fc:StepMultiple value="0"/>')
    message = handmade_error(tmp_path, plant_fmu, cache_dir, text)
    line = line_of(text, "fc:StepMultiple")
    assert message.endswith(f"example1.ssp!/SystemStructure.ssd, line {line}: component 'plant_b': "
                            "fc:StepMultiple value=\"0\" must be an integer >= 1")


def test_ssv_types_round_trip(tmp_path: Path, plant_fmu: Path) -> None:
    values = {"x": 1.5e-7, "n": -3, "flag": True, "label": "a <b> & c", "big": float("inf")}
    path = ssp.write_ssv(tmp_path / "set.ssv", values, name="scenario")
    assert ssp.read_ssv(path) == values
    assert etree.parse(str(path)).getroot().get("name") == "scenario"
    # with the FMU, values take the variables' types: 0 for the Real theta0 becomes 0.0
    path = ssp.write_ssv(tmp_path / "plant.ssv", {"theta0": 0, "n_modes": 2.0}, fmu=plant_fmu)
    assert ssp.read_ssv(path) == {"theta0": 0.0, "n_modes": 2}
    assert isinstance(ssp.read_ssv(path)["n_modes"], int)
    with pytest.raises(ssp.SspError, match="has no variable 'thetaa0'"):
        ssp.write_ssv(tmp_path / "bad.ssv", {"thetaa0": 0.1}, fmu=plant_fmu)


# --------------------------------------------------------------------------------------------
# Errors: one line, naming the file, the line and the problem
# --------------------------------------------------------------------------------------------

def test_schema_violation_names_file_and_line(tmp_path: Path, plant_fmu: Path,
                                              cache_dir: Path) -> None:
    text = HANDMADE_SSD.replace('startConnector="theta" ', "")
    message = handmade_error(tmp_path, plant_fmu, cache_dir, text)
    line = line_of(text, "<ssd:Connection ")
    assert message == (f"{tmp_path / 'example1.ssp'}!/SystemStructure.ssd, line {line}: Element "
                       "'ssd:Connection': The attribute 'startConnector' is required but missing.")


def test_schema_violation_inside_inline_parameter_set(tmp_path: Path, plant_fmu: Path,
                                                      cache_dir: Path) -> None:
    text = HANDMADE_SSD.replace('<ssv:Integer value="3"/>', '<ssv:Integer value="three"/>')
    message = handmade_error(tmp_path, plant_fmu, cache_dir, text)
    assert re.search(rf"SystemStructure\.ssd, line {line_of(text, 'three')}: Element 'ssv:Integer', "
                     r"attribute 'value': 'three' is not a valid value", message), message


def test_schema_violation_in_ssv_file(tmp_path: Path, plant_fmu: Path, cache_dir: Path) -> None:
    ssv = PLANT_SSV.replace('<ssv:Real value="0.0"/>', '<ssv:Reel value="0.0"/>')
    message = handmade_error(tmp_path, plant_fmu, cache_dir, ssv=ssv)
    assert re.search(rf"example1\.ssp!/resources/example1-plant\.ssv, line {line_of(ssv, 'Reel')}: "
                     r"Element 'ssv:Reel': This element is not expected\.", message), message


def test_malformed_xml_names_file_and_line(tmp_path: Path, plant_fmu: Path,
                                           cache_dir: Path) -> None:
    text = HANDMADE_SSD.replace("</ssd:Connections>", "</ssd:Connection>")
    message = handmade_error(tmp_path, plant_fmu, cache_dir, text)
    line = line_of(text, "</ssd:Connection>")
    assert re.fullmatch(rf".*example1\.ssp!/SystemStructure\.ssd, line {line}: malformed XML: "
                        r"Opening and ending tag mismatch: Connections line \d+ and Connection",
                        message), message
    ssv = PLANT_SSV.replace("</ssv:Parameters>", "")
    message = handmade_error(tmp_path / "2", plant_fmu, cache_dir, ssv=ssv)
    assert re.match(r".*example1\.ssp!/resources/example1-plant\.ssv, line \d+: malformed XML",
                    message), message


def test_connection_to_unknown_component(tmp_path: Path, plant_fmu: Path, cache_dir: Path) -> None:
    text = HANDMADE_SSD.replace('endElement="plant_b"', 'endElement="ghost"')
    message = handmade_error(tmp_path, plant_fmu, cache_dir, text)
    assert message.endswith(f"line {line_of(text, 'ghost')}: connection plant_a.theta -> "
                            "ghost.tau: unknown component 'ghost'")


def test_connection_to_undeclared_connector_or_wrong_causality(tmp_path: Path, plant_fmu: Path,
                                                               cache_dir: Path) -> None:
    text = HANDMADE_SSD.replace('endConnector="tau"', 'endConnector="tau_ext"')
    assert "component 'plant_b' declares no connector 'tau_ext'" in handmade_error(
        tmp_path / "1", plant_fmu, cache_dir, text)
    text = HANDMADE_SSD.replace('name="theta" kind="output"', 'name="tau_ext" kind="output"') \
        .replace('startConnector="theta"', 'startConnector="tau_ext"')
    message = handmade_error(tmp_path / "2", plant_fmu, cache_dir, text)
    assert "connector 'plant_a.tau_ext' is declared kind=\"output\" but the FMU variable has " \
           "causality=\"input\"" in message


def test_missing_fmu(tmp_path: Path, plant_fmu: Path, cache_dir: Path) -> None:
    message = handmade_error(tmp_path, plant_fmu, cache_dir, fmu=False)
    # libxml2 numbers an element by the line where its start tag ends
    line = line_of(HANDMADE_SSD, 'source="resources/FlexibleLinkPlant.fmu">')
    assert message.endswith(f"SystemStructure.ssd, line {line}: component 'plant_a': FMU "
                            "'resources/FlexibleLinkPlant.fmu' not found")


def test_parameters_are_checked_against_the_fmu(tmp_path: Path, plant_fmu: Path,
                                                cache_dir: Path) -> None:
    ssv = PLANT_SSV.replace('name="d_cos"', 'name="d_coss"')
    message = handmade_error(tmp_path / "1", plant_fmu, cache_dir, ssv=ssv)
    assert message.endswith(f"example1-plant.ssv, line {line_of(ssv, 'd_coss')}: parameter "
                            "'plant_a.d_coss': FlexibleLinkPlant.fmu has no variable 'd_coss'")
    text = HANDMADE_SSD.replace('<ssv:Integer value="3"/>', '<ssv:Real value="2.5"/>')
    message = handmade_error(tmp_path / "2", plant_fmu, cache_dir, text)
    assert "parameter 'plant_a.n_modes' is Integer in the FMU, but the value 2.5 is Real" in message
    text = HANDMADE_SSD.replace('name="plant_a.dtheta0"', 'name="plant_c.dtheta0"')
    message = handmade_error(tmp_path / "3", plant_fmu, cache_dir, text)
    assert "parameter 'plant_c.dtheta0' of system 'handmade': unknown component 'plant_c'" in message


def test_unsupported_features_are_refused_not_ignored(tmp_path: Path, plant_fmu: Path,
                                                      cache_dir: Path) -> None:
    text = HANDMADE_SSD.replace(
        'endConnector="tau"/>',
        'endConnector="tau"><ssc:LinearTransformation factor="2"/></ssd:Connection>')
    assert "ssc:LinearTransformation is not supported" in handmade_error(
        tmp_path / "1", plant_fmu, cache_dir, text)
    text = HANDMADE_SSD.replace('<ssd:Component name="plant_b"',
                                '<ssd:Component name="plant_b" type="application/x-ssp-package"')
    assert "components of type 'application/x-ssp-package' are not supported" in handmade_error(
        tmp_path / "2", plant_fmu, cache_dir, text)


def test_writer_refuses_what_the_fmu_does_not_have(tmp_path: Path, plant_fmu: Path) -> None:
    system = duo(plant_fmu)
    system.set_parameter("plant_a.no_such_thing", 1.0)
    with pytest.raises(ssp.SspError, match=re.escape(
            "parameter 'plant_a.no_such_thing': FlexibleLinkPlant.fmu has no variable "
            "'no_such_thing'")):
        ssp.write_ssp(system, tmp_path / "x.ssp")
    system = duo(plant_fmu)
    system.connect("plant_b.theta", "plant_a.theta")
    with pytest.raises(ssp.SspError, match=re.escape(
            "'plant_a.theta' has causality 'output', a connection end must be an input")):
        ssp.write_ssd(system, tmp_path / "x.ssd")
    system = duo(plant_fmu)
    system.components["plant_b"].fmu = tmp_path / "missing.fmu"
    with pytest.raises(ssp.SspError, match=r"component 'plant_b': FMU '.*missing\.fmu' not found"):
        ssp.write_ssp(system, tmp_path / "x.ssp")
    assert not (tmp_path / "x.ssp").exists()


def test_enumeration_values_are_read_as_their_integer(tmp_path: Path, plant_fmu: Path) -> None:
    """ssv:Enumeration holds an item name (SSP 1.0); FMI 2.0 sets an enumeration through
    fmi2SetInteger, so the reader maps the name to the item's value from the FMU's declared
    type. The plant FMU has no enumeration: the mapping is checked on a declared variable."""
    text = HANDMADE_SSD.replace(
        '<ssv:Parameter name="n_modes"><ssv:Integer value="3"/></ssv:Parameter>',
        '<ssv:Parameter name="law"><ssv:Enumeration value="cf_atsmc"/></ssv:Parameter>'
        '<ssv:Parameter name="flag"><ssv:Boolean value="true"/></ssv:Parameter>')
    system = ssp.read_system(unpacked(tmp_path / "enum", plant_fmu, text), check_fmus=False)
    assert system.components["plant_a"].parameters["law"] == "cf_atsmc"
    assert system.components["plant_a"].parameters["flag"] is True
    from flexcosim.system.model import coerce_value

    law = ssp.FmuVariable("law", "Enumeration", "parameter", "fixed",
                          (("atsmc", 1), ("cf_atsmc", 2), ("astsmc", 3)))
    assert coerce_value("cf_atsmc", law) == 2
    assert coerce_value("3", law) == 3 and coerce_value(1, law) == 1
    with pytest.raises(ValueError, match=r"'sat' is not one of its items: atsmc \(1\)"):
        coerce_value("sat", law)
    with pytest.raises(ssp.SspError, match="has no variable 'law'"):  # the real check still runs
        ssp.validate_ssp(tmp_path / "enum")


# --------------------------------------------------------------------------------------------
# What OMSimulator needs (docs/hosting.md#omsimulator): identifier names, its annotation
# --------------------------------------------------------------------------------------------

IDENTIFIER = re.compile(r"[a-zA-Z][a-zA-Z0-9_]*")


def _check_omsimulator_form(root: etree._Element) -> None:
    """Identifier model and system names; the system's first annotation OMSimulator's, with a
    fixed-step master at the OSP base step (OMSimulator reads only the first one); no
    annotation at the root, which OMSimulator refuses ("wrong xml schema detected")."""
    assert root.find(f"{{{SSD_NS}}}Annotations") is None
    system = root.find(f"{{{SSD_NS}}}System")
    for name in (root.get("name"), system.get("name")):
        assert IDENTIFIER.fullmatch(name), name
    annotations = system.find(f"{{{SSD_NS}}}Annotations")
    first = annotations.find(f"{{{ssp.SSC_NS}}}Annotation")
    assert first.get("type") == "org.openmodelica"
    oms = f"{{{ssp.xmltools.OMS_NAMESPACE}}}"
    master = first.find(f"{oms}Annotations/{oms}SimulationInformation/{oms}FixedStepMaster")
    assert master.get("description") == "oms-ma"
    osp = f"{{{ssp.OSP_NAMESPACE}}}"
    base = root.find(f".//{osp}Algorithm/{osp}FixedStepAlgorithm").get("baseStepSize")
    assert float(master.get("stepSize")) == float(base)
    assert etree.tostring(root).count(b"xmlns:oms=") == 1 and first.prefix == "ssc"
    assert master.prefix == "oms"                  # OMSimulator matches "oms:..." literally


def test_written_ssd_has_identifier_names_and_the_omsimulator_annotation(
        tmp_path: Path, plant_fmu: Path) -> None:
    from fmpy.ssp.ssd import read_ssd

    system = duo(plant_fmu)
    system.name = "example1-cf-atsmc"
    archive = ssp.write_ssp(system, tmp_path / "example1-cf-atsmc.ssp")
    with zipfile.ZipFile(archive) as zf:
        root = etree.fromstring(zf.read("SystemStructure.ssd"))
        assert "resources/example1-cf-atsmc-plant_a.ssv" in zf.namelist()  # files keep names
    _check_omsimulator_form(root)
    assert root.get("name") == "example1_cf_atsmc"
    read_ssd(str(archive), validate=True)
    assert ssp.read_system(archive).name == "example1_cf_atsmc"
    assert ssp.writing.ssd_identifier("1st system") == "s1st_system"
    assert ssp.writing.ssd_identifier("closed_loop") == "closed_loop"


def test_every_built_archive_is_valid_and_in_the_form_omsimulator_loads(built: Path) -> None:
    from fmpy.ssp.ssd import read_ssd

    archives = sorted((built / "ssp").glob("*.ssp")) + sorted((built / "ssp").glob("native/*.ssp"))
    assert len(archives) >= 14
    for archive in archives:
        read_ssd(str(archive), validate=True)
        with zipfile.ZipFile(archive) as zf:
            _check_omsimulator_form(etree.fromstring(zf.read("SystemStructure.ssd")))


def test_power_bonds_are_written_in_the_system_and_read_from_the_root_as_before(
        built: Path, tmp_path: Path) -> None:
    """The bonds sit in ssd:System's second annotation (OSP), after OMSimulator's; an archive
    written with them at the root, as before (docs/cosimulation.md#power-bonds), reads the same."""
    from flexcosim.packaging.fmus import HUB_POWER_BOND

    archive = built / "ssp" / "native" / "example1-cf-atsmc.ssp"
    with zipfile.ZipFile(archive) as zf:
        root = etree.fromstring(zf.read("SystemStructure.ssd"))
    annotations = root.find(f"{{{SSD_NS}}}System/{{{SSD_NS}}}Annotations")
    kinds = [a.get("type") for a in annotations]
    assert kinds == ["org.openmodelica", "com.opensimulationplatform"]
    assert ssp.read_system(archive).power_bonds == [HUB_POWER_BOND]
    annotations.remove(bonds := annotations[1])
    etree.SubElement(root, f"{{{SSD_NS}}}Annotations").append(bonds)
    old = tmp_path / archive.name
    with zipfile.ZipFile(archive) as zin, zipfile.ZipFile(old, "w") as zout:
        for info in zin.infolist():
            data = zin.read(info)
            zout.writestr(info, etree.tostring(root) if info.filename == "SystemStructure.ssd" else data)
    assert ssp.read_system(old).power_bonds == [HUB_POWER_BOND]


# --------------------------------------------------------------------------------------------
# Hostile archives and unwritable caches: one line, nothing left behind
# --------------------------------------------------------------------------------------------

def test_entity_reference_in_the_content_is_one_line(tmp_path: Path, plant_fmu: Path,
                                                     cache_dir: Path) -> None:
    """Entities are never expanded; one in the content (even an internal, harmless one) is
    refused naming the file, the line and the entity, not lxml's internal schema error."""
    text = HANDMADE_SSD.replace('<?xml version="1.0" encoding="UTF-8"?>\n',
                                '<?xml version="1.0" encoding="UTF-8"?>\n'
                                '<!DOCTYPE x [<!ENTITY hello "plant">]>\n')
    text = text.replace("<ssd:Elements>", "&hello;<ssd:Elements>")
    message = handmade_error(tmp_path, plant_fmu, cache_dir, text)
    assert message == (f"{tmp_path / 'example1.ssp'}!/SystemStructure.ssd, line "
                       f"{line_of(text, '&hello;')}: entity reference &hello; in the content: "
                       "SSP files are read without expanding entities"), message


def _zeros_archive(tmp_path: Path, plant_fmu: Path, size: int) -> Path:
    """The handmade archive with one more entry of ``size`` zero bytes (deflated to ~1/1000)."""
    archive = pack(unpacked(tmp_path / "src", plant_fmu), tmp_path / "example1.ssp")
    with zipfile.ZipFile(archive, "a", compression=zipfile.ZIP_DEFLATED) as zf:
        with zf.open("resources/zeros.bin", "w") as stream:
            chunk = bytes(1 << 20)
            for _ in range(size >> 20):
                stream.write(chunk)
    return archive


def _leftovers(cache_dir: Path) -> list[Path]:
    return [p for p in cache_dir.rglob("*") if p.is_file()] if cache_dir.exists() else []


def test_archive_expanding_beyond_the_limit_is_refused_before_extracting(
        tmp_path: Path, plant_fmu: Path, cache_dir: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A zip bomb is refused from the zip directory: nothing is written to the cache."""
    archive = _zeros_archive(tmp_path, plant_fmu, 8 << 20)
    monkeypatch.setenv("FLEXCOSIM_MAX_EXTRACT_MB", "4")
    with pytest.raises(ssp.SspError) as caught:
        ssp.read_system(archive, cache_dir=cache_dir)
    assert re.fullmatch(re.escape(f"{archive}: the archive expands to ") + r"8\.\d MiB, more than "
                        r"the limit of 4 MiB \(FLEXCOSIM_MAX_EXTRACT_MB raises it\)",
                        str(caught.value)), str(caught.value)
    assert _leftovers(cache_dir) == []
    monkeypatch.setenv("FLEXCOSIM_MAX_EXTRACT_MB", "oops")
    with pytest.raises(ssp.SspError, match=r"FLEXCOSIM_MAX_EXTRACT_MB=oops: must be a number of "
                                           r"MiB > 0"):
        ssp.read_system(archive, cache_dir=cache_dir)


def test_archive_entry_compressed_beyond_the_ratio_is_refused(
        tmp_path: Path, plant_fmu: Path, cache_dir: Path) -> None:
    """32 MiB of zeros deflate about 1000 : 1, far beyond what an FMU or an XML file does."""
    archive = _zeros_archive(tmp_path, plant_fmu, 32 << 20)
    with pytest.raises(ssp.SspError) as caught:
        ssp.read_system(archive, cache_dir=cache_dir)
    assert re.fullmatch(re.escape(f"{archive}: archive member 'resources/zeros.bin' expands ")
                        + r"\d+ times \(32\.0 MiB from \d+ bytes\), more than the limit of 200 "
                        r"times for a member above 1 MiB", str(caught.value)), str(caught.value)
    assert _leftovers(cache_dir) == []


def test_archive_whose_directory_understates_a_size_writes_no_more(
        tmp_path: Path, plant_fmu: Path, cache_dir: Path) -> None:
    """The sizes of the zip directory can lie: the extraction counts what it writes and stops
    at the declared size (one line; the half-extracted folder is removed)."""
    archive = _zeros_archive(tmp_path, plant_fmu, 2 << 20)
    data = bytearray(archive.read_bytes())
    with zipfile.ZipFile(archive) as zf:
        info = zf.getinfo("resources/zeros.bin")
    central = data.rfind(b"PK\x01\x02", 0, data.rfind(b"resources/zeros.bin"))
    assert int.from_bytes(data[central + 24:central + 28], "little") == info.file_size == 2 << 20
    data[central + 24:central + 28] = (1000).to_bytes(4, "little")  # the directory says 1000 B
    archive.write_bytes(bytes(data))
    with pytest.raises(ssp.SspError) as caught:
        ssp.read_system(archive, cache_dir=cache_dir)
    assert str(caught.value).startswith(f"{archive}: "), str(caught.value)
    assert "\n" not in str(caught.value)
    assert _leftovers(cache_dir) == []


def test_unwritable_cache_folder_falls_back_to_a_private_temporary_one(
        tmp_path: Path, plant_fmu: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A read-only $HOME or cache mount: the archive is extracted under the temporary folder
    (a folder of this user only); if that fails too, one line naming FLEXCOSIM_CACHE_DIR."""
    archive = pack(unpacked(tmp_path / "src", plant_fmu), tmp_path / "example1.ssp")
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    unwritable = blocker / "cache"  # mkdir fails there, as on a read-only mount (also as root)
    monkeypatch.setenv("FLEXCOSIM_CACHE_DIR", str(unwritable))
    monkeypatch.setattr("tempfile.tempdir", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    system = ssp.read_system(archive)
    assert system.components["plant_a"].fmu.is_relative_to(tmp_path / "tmp")
    assert (tmp_path / "tmp" / f"flexcosim-{os.getuid()}").stat().st_mode & 0o077 == 0
    monkeypatch.setattr("tempfile.tempdir", str(blocker / "tmp"))
    with pytest.raises(ssp.SspError) as caught:
        ssp.read_system(archive)
    assert str(caught.value) == (
        f"{archive}: cannot extract the archive: neither the cache folder {unwritable / 'ssp'} "
        f"nor {blocker / 'tmp' / f'flexcosim-{os.getuid()}' / 'ssp'} can be written (Not a "
        "directory); set FLEXCOSIM_CACHE_DIR to a writable folder")
