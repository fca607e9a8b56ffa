"""Provenance names the machine precisely enough to explain a difference: the CPU's family,
model and vector extension, and the BLAS kernels OpenBLAS chose for it."""

import os
import platform
import subprocess
import sys

import pytest

from wbmpc.evaluation.provenance import blas_description, machine_description, provenance


def _cpu_flags() -> set[str]:
    try:
        with open("/proc/cpuinfo") as f:
            return next((set(line.split(":", 1)[1].split()) for line in f
                         if line.startswith("flags")), set())
    except OSError:
        return set()


def test_the_machine_names_the_cpu_family_and_its_widest_vector_extension():
    text = machine_description()
    assert f"{os.cpu_count()} logical cores" in text and platform.python_version() in text
    flags = _cpu_flags()
    if "avx512f" in flags:
        assert "AVX-512" in text
    elif "avx2" in flags:
        assert "AVX2" in text and "AVX-512" not in text
    if flags:
        assert "family " in text and " model " in text


def test_the_blas_libraries_are_listed_with_their_kernels():
    listed = blas_description()
    assert any(entry.endswith("(numpy)") for entry in listed), listed
    if platform.machine() == "x86_64":
        assert all(" kernels" in entry for entry in listed), listed
    assert provenance(["wbmpc", "evaluate"])["blas"] == listed


@pytest.mark.skipif(platform.machine() != "x86_64" or not {"avx2", "fma"} <= _cpu_flags(),
                    reason="the Haswell kernels need an x86-64 CPU with AVX2 and FMA")
def test_openblas_coretype_chooses_the_kernels_that_are_listed():
    env = dict(os.environ, OPENBLAS_CORETYPE="Haswell")
    out = subprocess.run([sys.executable, "-c", "from wbmpc.evaluation.provenance import "
                          "blas_description; print('|'.join(blas_description()))"],
                         env=env, capture_output=True, text=True, timeout=120, check=True)
    listed = out.stdout.strip().split("|")
    assert listed and all("Haswell kernels" in entry for entry in listed), listed
