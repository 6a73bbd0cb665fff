"""Raw-file writers of the testbench: one module per format, plus the day writer.

=============  ===============================================  ==========================
module         writes                                            main function
=============  ===============================================  ==========================
``can``        Vector BLF / ASC, HS-CAN + single wire            :func:`write_can_log`
``easylog``    Lascar EasyLog USB export (.csv)                  :func:`write_easylog`
``toa5``       Campbell TOA5 weather table (.dat)                :func:`write_toa5`
``flowbench``  orifice-plate manometer readings (.csv)           :func:`write_flowbench`
``manifest``   ``testday.yaml`` and the truth JSON               :func:`write_manifest`,
                                                                 :func:`write_truth`
``day``        a whole raw test-day folder                       :func:`write_day`
=============  ===============================================  ==========================
"""

from thermid.testbench.writers.can import build_can_frames, encode_raw, write_can_log
from thermid.testbench.writers.day import POSITION_COLUMNS, write_day
from thermid.testbench.writers.easylog import write_easylog
from thermid.testbench.writers.flowbench import write_flowbench
from thermid.testbench.writers.manifest import manifest_yaml, write_manifest, write_truth
from thermid.testbench.writers.toa5 import write_toa5

__all__ = [
    "POSITION_COLUMNS",
    "build_can_frames",
    "encode_raw",
    "manifest_yaml",
    "write_can_log",
    "write_day",
    "write_easylog",
    "write_flowbench",
    "write_manifest",
    "write_toa5",
    "write_truth",
]
