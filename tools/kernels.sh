#!/usr/bin/env bash
# Copyright 2026 forest_ros maintainers. Licensed under the Apache License, Version 2.0.
#
# Kernel sets for the numerics check: `source tools/kernels.sh NAME` caps the instruction set
# of every numeric library the project calls: MKL (torch's GEMM), oneDNN (convolutions),
# ATen's own vectorized kernels and OpenCV's dispatched ones. NAME is default | avx2 | avx |
# sse4_2. Each library caps a set the CPU lacks to what the CPU has, so any name is safe on
# any x86-64 machine (and ignored elsewhere).
unset MKL_ENABLE_INSTRUCTIONS ONEDNN_MAX_CPU_ISA ATEN_CPU_CAPABILITY OPENCV_CPU_DISABLE
case "${1:-default}" in
  default) ;;
  avx2)   export MKL_ENABLE_INSTRUCTIONS=AVX2 ONEDNN_MAX_CPU_ISA=AVX2 ATEN_CPU_CAPABILITY=avx2 \
                 OPENCV_CPU_DISABLE=AVX512F ;;
  avx)    export MKL_ENABLE_INSTRUCTIONS=AVX ONEDNN_MAX_CPU_ISA=AVX ATEN_CPU_CAPABILITY=default \
                 OPENCV_CPU_DISABLE=AVX512F,AVX2,FMA3 ;;
  sse4_2) export MKL_ENABLE_INSTRUCTIONS=SSE4_2 ONEDNN_MAX_CPU_ISA=SSE41 \
                 ATEN_CPU_CAPABILITY=default OPENCV_CPU_DISABLE=AVX512F,AVX2,FMA3,AVX ;;
  *) echo "kernels.sh: unknown kernel set '$1' (default|avx2|avx|sse4_2)" >&2
     return 2 2>/dev/null || exit 2 ;;
esac
