"""The job, as a library: read -> map -> detail -> unmap -> write.

:func:`detail_file` runs one shot (:mod:`.shot`), :func:`detail_batch` many (:mod:`.batch`);
:func:`detail_animations` details the channels of animations in memory (:mod:`.channels`):
one pass (:mod:`.detail_pass`) against the run's references, deciding which are detailed
(:mod:`.coverage`) and which are coupled as twins (:mod:`.twins`), then the same pass against
the built-in take for what the first left as blocked (docs/algorithm.md rule 8).
The format adapters, the map table, the reference readers and the sampler each do one step
and know nothing of the others.
"""

from .batch import BatchSummary, ShotResult, detail_batch
from .provenance import provenance, sha256_of
from ..mapping import IDLE_REASON, skips_idle
from ..reference.library import ReferenceLibrary
from ..results import ChannelResult, RunSummary, TwinResult, Untouched
from .channels import DetailedAnimations, detail_animations
from .run_options import Extras, RunOptions, channel_seed
from .shot import detail_file

__all__ = [
    "BatchSummary",
    "ShotResult",
    "detail_batch",
    "IDLE_REASON",
    "ChannelResult",
    "DetailedAnimations",
    "Extras",
    "ReferenceLibrary",
    "RunOptions",
    "RunSummary",
    "TwinResult",
    "Untouched",
    "channel_seed",
    "detail_animations",
    "detail_file",
    "provenance",
    "sha256_of",
    "skips_idle",
]
