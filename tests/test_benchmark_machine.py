"""benchmarks/_machine.py: the share of the cores other work takes while a benchmark times."""

import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

from _machine import busy_cores, busy_cores_note  # noqa: E402

from miscgrasp_drake.machine import cpu_description  # noqa: E402


@pytest.mark.skipif(not Path("/proc/stat").exists(), reason="Linux /proc/stat only")
def test_busy_cores_is_between_none_and_all_of_them():
    busy = busy_cores(0.2)
    assert busy is not None and -1e-6 <= busy <= (os.cpu_count() or 1) + 1e-6


def test_the_note_names_the_figure_or_says_it_is_unknown():
    assert "1.5 of" in busy_cores_note(1.5)
    assert "not measured" in busy_cores_note(None)


def test_the_cpu_is_named_with_its_widest_vector_instructions():
    avx512 = "model name\t: AMD EPYC\nflags\t\t: fpu avx2 avx512f avx512_bf16\n"
    avx2 = "model name\t: Intel Xeon\nflags\t\t: fpu avx2\nmodel name\t: Intel Xeon\n"
    assert cpu_description(avx512).startswith("AMD EPYC, ")
    assert cpu_description(avx512).endswith("AVX-512 with BF16")
    assert cpu_description(avx2).endswith("cores, AVX2")
    assert cpu_description("") is None


def test_native_bfloat16_is_read_from_the_cpu_flags():
    from miscgrasp_drake.machine import cpu_has_native_bf16

    assert cpu_has_native_bf16("flags\t: fpu avx512f avx512_bf16\n")
    assert cpu_has_native_bf16("flags\t: fpu amx_bf16\n")
    assert not cpu_has_native_bf16("flags\t: fpu avx2\n")
    assert not cpu_has_native_bf16("")
