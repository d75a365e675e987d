/* Start-up probe (issue 8, item 7): what loading polyrsa's kernels costs once the NVRTC output
 * is cached. Times cuInit, the primary context, and cuModuleLoadData of (a) the cached PTX,
 * which the driver compiles to machine code unless its own JIT cache has it, and (b) a CUBIN
 * of the same PTX (ptxas), which needs no compilation. Usage: module_load <ptx file> [cubin] */
#include <cuda.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

static double now(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return t.tv_sec + 1e-9 * t.tv_nsec;
}

static char *slurp(const char *path, size_t *size)
{
    FILE *f = fopen(path, "rb");
    if (!f) return NULL;
    fseek(f, 0, SEEK_END);
    *size = (size_t)ftell(f);
    fseek(f, 0, SEEK_SET);
    char *data = malloc(*size + 1);
    if (fread(data, 1, *size, f) != *size) { fclose(f); return NULL; }
    data[*size] = 0;
    fclose(f);
    return data;
}

int main(int argc, char **argv)
{
    if (argc < 2) return 2;
    size_t size;
    char *ptx = slurp(argv[1], &size);
    if (!ptx) return 2;
    double t0 = now();
    CUdevice device;
    CUcontext context;
    CUmodule module;
    cuInit(0);
    double t1 = now();
    cuDeviceGet(&device, 0);
    cuDevicePrimaryCtxRetain(&context, device);
    cuCtxSetCurrent(context);
    double t2 = now();
    CUresult r = cuModuleLoadData(&module, ptx);
    double t3 = now();
    printf("cuInit %.1f ms, context %.1f ms, PTX module load %.1f ms (%s, %zu bytes)",
           1e3 * (t1 - t0), 1e3 * (t2 - t1), 1e3 * (t3 - t2), r == CUDA_SUCCESS ? "ok" : "FAILED", size);
    if (argc > 2) {
        char *cubin = slurp(argv[2], &size);
        double t4 = now();
        CUmodule second;
        r = cubin ? cuModuleLoadData(&second, cubin) : CUDA_ERROR_FILE_NOT_FOUND;
        printf(", CUBIN module load %.1f ms (%s, %zu bytes)", 1e3 * (now() - t4), r == CUDA_SUCCESS ? "ok" : "FAILED", size);
    }
    printf("\n");
    return 0;
}
