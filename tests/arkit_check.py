"""Run OpenUSD's ARKit compliance rules on one .usdz; print them as JSON.

usage: PYTHON arkit_check.py FILE.usdz, where PYTHON has a usd-core that still ships
``pxr.UsdUtils.complianceChecker`` (24.8; 26.x dropped it for pxr.UsdValidation, which
has no ARKit rules). Prints the errors, failed checks, warnings and the prims a rule
could not run on, as JSON.
"""

import json
import sys

from pxr import Tf
from pxr.UsdUtils.complianceChecker import ComplianceChecker, ShaderPropertyTypeConformanceChecker

# usd-core's wheels ship without usdHydra's shaderDefs.usda, so the base rule that looks
# UsdPreviewSurface up in the Sdr registry raises; it is reported as not run, every
# other rule (all the ARKit ones) runs.
_not_run = []
_check = ShaderPropertyTypeConformanceChecker.CheckPrim


def _guarded(self, prim):
    try:
        _check(self, prim)
    except Tf.ErrorException:
        _not_run.append(str(prim.GetPath()))


ShaderPropertyTypeConformanceChecker.CheckPrim = _guarded

checker = ComplianceChecker(arkit=True, skipARKitRootLayerCheck=False, rootPackageOnly=False)
checker.CheckCompliance(sys.argv[1])
print(
    json.dumps(
        {
            "errors": checker.GetErrors(),
            "failed": checker.GetFailedChecks(),
            "warnings": checker.GetWarnings(),
            "not_run": sorted(set(_not_run)),
        }
    )
)
