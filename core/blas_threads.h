#pragma once
// The thread count of the BLAS library behind Ceres, SuiteSparse and
// libtorch.

namespace seereach {

// Sets OpenBLAS's thread count when the BLAS in the process is OpenBLAS
// (looked up at run time: Debian's alternatives may select another BLAS);
// returns false when it is not. OpenBLAS otherwise starts one thread per
// core: they spin in sched_yield between calls, taking the cores from
// seereach's own workers, and its blocked factorisations sum in an order
// that depends on the count, so results would depend on the machine's core
// count (docs/BENCHMARKS.md, "Start-up and BLAS threads").
bool SetBlasThreads(int threads);

}  // namespace seereach
