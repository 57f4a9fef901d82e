# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
"""The networks' arithmetic: bfloat16 autocast where the hardware has it, float32 elsewhere.

``auto`` (the front ends' default) picks bf16 at start-up on a CPU with AMX tiles or
AVX512-BF16 (where oneDNN runs bfloat16 matrix products natively) or a CUDA device that
supports it, and fp32 everywhere else, including where the kernel set is capped below bf16
(``ONEDNN_MAX_CPU_ISA``, tools/kernels.sh). ``bf16`` forces autocast (on a CPU without those
units it runs, emulated and slower); ``fp32`` forces float32. The choice and its reason are
reported (``Precision.describe``): in foresight_node's /diagnostics and the training log.

Under autocast the matrix products and convolutions run in bfloat16 with float32
accumulation; losses, the diffusion scheduler's arithmetic and everything handed to numpy
stay float32 (callers cast with ``.float()``).
"""

from __future__ import annotations

from contextlib import nullcontext
from dataclasses import dataclass
import os
from typing import Any

import torch

from forest_model.errors import InvalidInputError
from forest_model.settings import setting

__all__ = ['FP32', 'PRECISIONS', 'Precision', 'PrecisionSettings', 'bf16_hardware',
           'resolve_precision']

PRECISIONS = ('auto', 'fp32', 'bf16')

#: ONEDNN_MAX_CPU_ISA values that still let oneDNN use bfloat16 instructions.
_BF16_ISAS = ('ALL', 'AVX512_CORE_BF16', 'AVX512_CORE_AMX', 'AVX512_CORE_AMX_FP16',
              'AVX10_1_512', 'AVX10_1_512_AMX', 'AVX10_1_512_AMX_FP16', 'AVX10_2_512',
              'AVX10_2_512_AMX_2')


@dataclass(frozen=True)
class PrecisionSettings:
    """How the networks compute (one declaration for the node, eval, train and benches)."""

    precision: str = setting(
        'auto', "arithmetic of the networks: 'bf16' = bfloat16 autocast (matrix products and "
        "convolutions in bf16, float32 accumulation), 'fp32' = float32, 'auto' = bf16 where "
        'the CPU has AMX or AVX512-BF16 (or the CUDA device supports it), else fp32',
        choices=PRECISIONS)


def bf16_hardware(device: str | torch.device = 'cpu') -> tuple[bool, str]:
    """(whether device runs bfloat16 natively, why) for the kernel set of this process."""
    device = torch.device(device)
    if device.type == 'cuda':
        ok = torch.cuda.is_available() and torch.cuda.is_bf16_supported()
        return ok, f'CUDA device {"supports" if ok else "does not support"} bf16'
    if device.type != 'cpu':
        return False, f'no bf16 detection for {device.type}'
    units = [name for name, probe in (('AMX', 'is_amx_tile_supported'),
                                      ('AVX512-BF16', 'is_avx512_bf16_supported'))
             if getattr(torch.cpu, '_' + probe, lambda: False)()]
    if not units:
        return False, 'this CPU has neither AMX nor AVX512-BF16'
    isa = os.environ.get('ONEDNN_MAX_CPU_ISA', 'ALL').upper()
    if isa not in _BF16_ISAS:
        return False, f'this CPU has {" and ".join(units)}, but ONEDNN_MAX_CPU_ISA={isa} caps it'
    return True, f'this CPU has {" and ".join(units)}'


@dataclass(frozen=True)
class Precision:
    """A resolved precision: bf16 or fp32, with what was asked and why it was chosen."""

    name: str                 # 'bf16' | 'fp32'
    requested: str            # 'auto' | 'fp32' | 'bf16'
    reason: str
    device_type: str = 'cpu'

    @property
    def bf16(self) -> bool:
        return self.name == 'bf16'

    def autocast(self) -> Any:
        """The context the networks run in: bf16 autocast, or nothing for fp32."""
        if not self.bf16:
            return nullcontext()
        return torch.autocast(self.device_type, dtype=torch.bfloat16)

    def describe(self) -> str:
        """'bf16 (auto: this CPU has AMX)', 'fp32 (forced)', ..."""
        how = 'forced' if self.requested != 'auto' else f'auto: {self.reason}'
        return f'{self.name} ({how})'


FP32 = Precision('fp32', 'fp32', 'forced')


def resolve_precision(requested: str = 'auto', device: str | torch.device = 'cpu'
                      ) -> Precision:
    """The precision to run with on device: ``requested`` unless it is 'auto'."""
    if requested not in PRECISIONS:
        raise InvalidInputError(f'precision: must be one of {", ".join(PRECISIONS)}, got '
                                f'{requested!r}')
    kind = torch.device(device).type
    if requested != 'auto':
        return Precision(requested, requested, 'forced', kind)
    ok, why = bf16_hardware(device)
    return Precision('bf16' if ok else 'fp32', 'auto', why, kind)
