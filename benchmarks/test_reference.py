"""The reference operation: one ``pin.computeJointJacobians(model, data, q)`` call on the UR5.

Every step figure is also given as a ratio to it (``ratio_to_reference``), so that figures taken on
different machines compare. The session fixture ``reference`` (batches of 500 calls, see
``conftest.py``) is the value used for the ratios; this case times it again through
pytest-benchmark (50 calls per round) so that it is in the JSON file beside the others.
"""

import pinocchio as pin


def test_reference_compute_joint_jacobians(bench, reference):
    model, data, q = reference["model"], reference["data"], reference["q"]
    row = bench.measure(lambda: pin.computeJointJacobians(model, data, q), iterations=50,
                        kind="reference", case="reference computeJointJacobians")
    if "median_us" in row:
        bench.benchmark.extra_info["session_reference_us"] = reference["reference_us"]
