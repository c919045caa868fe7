"""gpp.machine: the CPU's model and flags read from cpuinfo, and the machine fields of benchmark records."""

from __future__ import annotations

from gpp.machine import cpu_flags, cpu_model, machine_record
from gpp.perception.success import cpu_has_bf16_units

AMD = "processor\t: 0\nvendor_id\t: AuthenticAMD\nmodel name\t: AMD EPYC\nflags\t\t: fpu sse fma avx avx2\n\n"
INTEL = (
    "processor\t: 0\nmodel name\t: Intel(R) Xeon(R) Platinum 8488C\n"
    "flags\t\t: fpu avx2 avx512f amx_bf16 amx_tile\n"
    "\nprocessor\t: 1\nmodel name\t: another\nflags\t\t: fpu\n"
)


def test_the_cpu_model_and_flags_come_from_the_first_processor_in_cpuinfo(tmp_path):
    amd, intel = tmp_path / "amd", tmp_path / "intel"
    amd.write_text(AMD)
    intel.write_text(INTEL)
    assert cpu_model(amd) == "AMD EPYC" and cpu_model(intel) == "Intel(R) Xeon(R) Platinum 8488C"
    assert cpu_flags(amd) == {"fpu", "sse", "fma", "avx", "avx2"}
    assert "amx_bf16" in cpu_flags(intel) and "avx512f" in cpu_flags(intel)
    assert not cpu_has_bf16_units(amd) and cpu_has_bf16_units(intel)
    missing = tmp_path / "none"
    assert cpu_flags(missing) == frozenset() and not cpu_has_bf16_units(missing)
    assert isinstance(cpu_model(missing), str)


def test_benchmark_records_name_the_backend_devices_and_cpu():
    record = machine_record()
    assert record["backend"] == "cpu" and record["devices"] and record["cpu_cores"] >= 1
    assert record["processor"] == cpu_model() and record["machine"]
