"""Calls on a freed FMU instance (issue 21, item 12): ``fmi2FreeInstance`` twice, or
``fmi2DoStep``, ``fmi2GetReal``, ``fmi2Terminate`` after it, crashed the process (FMI 2.0 leaves
them undefined). The C layer keeps a registry of its live instances: a second free is ignored
and any other call on a freed instance returns fmi2Error, while the other instances go on.

Run in a subprocess, with FMPy's low-level FMU2Slave on the project's FMU (the suite's
``tiltrotor_fmu_path``), so that a crash fails the test instead of killing pytest.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

SCRIPT = textwrap.dedent('''
    import ctypes, json, sys
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    path, directory = sys.argv[1], sys.argv[2]
    extract(path, directory)
    md = read_model_description(path)
    def slave(name):
        s = FMU2Slave(guid=md.guid, unzipDirectory=directory,
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        s.instantiate()
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
        return s
    a, b = slave("a"), slave("b")
    dll = a.dll  # the raw C functions: FMPy's wrappers raise on fmi2Error, and freeInstance unloads the library
    dll.fmi2DoStep.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]
    dll.fmi2DoStep.restype = ctypes.c_int
    dll.fmi2Terminate.argtypes = dll.fmi2FreeInstance.argtypes = [ctypes.c_void_p]
    dll.fmi2Terminate.restype = ctypes.c_int
    dll.fmi2GetReal.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_uint), ctypes.c_size_t,
                                ctypes.POINTER(ctypes.c_double)]
    dll.fmi2GetReal.restype = ctypes.c_int
    vr, value = (ctypes.c_uint * 1)(0), (ctypes.c_double * 1)()
    result = {"before": dll.fmi2DoStep(a.component, 0.0, 0.01, 1)}
    dll.fmi2FreeInstance(a.component)
    print("freed once", flush=True)
    dll.fmi2FreeInstance(a.component)
    print("freed twice", flush=True)
    for _ in range(3):  # allocations that may reuse the freed memory
        ctypes.create_string_buffer(4096)
    result["do_step"] = dll.fmi2DoStep(a.component, 0.01, 0.01, 1)
    result["get_real"] = dll.fmi2GetReal(a.component, vr, 1, value)
    result["terminate"] = dll.fmi2Terminate(a.component)
    dll.fmi2FreeInstance(None)
    result["other"] = dll.fmi2DoStep(b.component, 0.0, 0.01, 1)
    b.terminate()
    b.freeInstance()
    print(json.dumps(result))
''')


def test_calls_on_a_freed_instance_are_errors_not_crashes(tiltrotor_fmu_path, tmp_path) -> None:
    done = subprocess.run([sys.executable, "-c", SCRIPT, str(tiltrotor_fmu_path), str(tmp_path / "fmu")],
                          capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 0, (f"the process ended with {done.returncode} after {done.stdout.splitlines()!r}: "
                                  f"{done.stderr.strip()[-500:]}")
    result = json.loads(done.stdout.splitlines()[-1])
    fmi2OK, fmi2Error = 0, 3
    assert result == {"before": fmi2OK, "do_step": fmi2Error, "get_real": fmi2Error, "terminate": fmi2Error,
                      "other": fmi2OK}, result
