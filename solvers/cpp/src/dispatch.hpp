#pragma once
// Kernels marked FLIPBENCH_KERNEL (the particle batch kernels, the CG loop
// and its preconditioner sweeps) are compiled twice by GCC on x86-64, for plain
// x86-64 (SSE2) and for x86-64-v3 (AVX2), and the dynamic loader picks the one
// the CPU runs (target_clones). The build passes -ffp-contract=off, so the
// AVX2 clone fuses no multiply-add and both give the same bits (the particle
// checksum of flipcore_bench). A build that already targets AVX2 needs no
// clones; -DFLIPBENCH_NO_CLONES builds the plain x86-64 kernels only.
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__) && !defined(__AVX2__) && \
    !defined(FLIPBENCH_NO_CLONES)
#define FLIPBENCH_KERNEL __attribute__((target_clones("arch=x86-64-v3", "default")))
#else
#define FLIPBENCH_KERNEL
#endif
