/* Lets the host compiler read stages.cu: the CUDA qualifiers and built-ins as plain C++, so a
 * syntax or type error in GPU-only code fails CI on a machine without CUDA (tests/kernels.rs). */
#define __global__
#define __device__
#define __host__
#define __launch_bounds__(...)
struct rsa_shim_dim3 { unsigned int x, y, z; };
static rsa_shim_dim3 blockIdx, blockDim, threadIdx;
#include <math.h>
#define __shared__
static inline void __syncthreads() {}
static inline unsigned int __shfl_up_sync(unsigned int, unsigned int value, unsigned int) { return value; }
