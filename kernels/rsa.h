/* Plain C data shared by the kernels (CUDA and host builds) and by Rust (bindgen mirror in
 * src/kernel/rsa_sys.rs). Keep it to fixed-size types: the same bytes cross the PCIe bus, the
 * host FFI and the kernel parameter space. */
#ifndef POLYRSA_RSA_H
#define POLYRSA_RSA_H

#ifdef __CUDACC_RTC__
typedef unsigned int uint32_t;
typedef unsigned long long uint64_t;
typedef unsigned char uint8_t;
#else
#include <math.h>
#include <stdint.h>
#endif

/* The precision of every coordinate, size and test (--precision). The double build keeps
 * world coordinates; the single build (RSA_SINGLE, for GPUs with slow FP64) cannot: float
 * resolves 2^-24 of a number, so an absolute x in a world of 10^3 cells would blur at 10^-4 of a
 * cell, far above the voxel sizes saturation needs. So there every position is cell-relative
 * (RSA_CELL_RELATIVE): the neighbour-grid cell it lies in, and x, y as fractions of that cell
 * ([0, 1]), the angle as a fraction of angle_range. Voxel corners and sides are then dyadic
 * fractions, exact in float down to 2^-24 of a cell, so the children of a split tile their
 * parent exactly, down to 2^-24 of a cell, where a voxel holds a single lattice position
 * (RSA_LATTICE). Lengths (the geometry's frame) are fractions times cell_size, near the
 * cell, so they keep float's full relative precision. RSA_R(x) writes a constant in the
 * build's precision, so the single build has no double arithmetic at all. */
#ifdef RSA_SINGLE
typedef float real;
#define RSA_CELL_RELATIVE 1
#else
typedef double real;
#define RSA_CELL_RELATIVE 0
#endif
#define RSA_R(x) ((real)(x))
/* The single build's positions are lattice points: multiples of 2^-24 of a cell and of the
 * angle range (philox.h, rsa_lattice_offset). */
#define RSA_LATTICE RSA_R(1.0 / 16777216.0)

/* Per-item stage functions compile for the GPU (NVRTC) and for the host (cpu.c, gcc) alike. */
#if defined(__CUDACC__) || defined(__CUDACC_RTC__)
#define RSA_HOSTDEVICE __host__ __device__ static inline
#else
#define RSA_HOSTDEVICE static inline
#endif

/* Every kernel launch uses blocks of this many threads (thesis 4.1.2). */
#define RSA_BLOCK_SIZE 512
/* Cap of Params.cover_depth: stage E's union test, and at most 3 levels of sub-voxels
 * (8^3 at most per voxel) for the splits the voxel cap refused. */
#define RSA_MAX_COVER_DEPTH 4
/* Largest polydisk the kernels accept (Params carries the disks by value). */
#define RSA_MAX_DISKS 64
/* buckets of the x-order table that starts rsa_window_start's search (Params.disk_x_bucket) */
#define RSA_X_BUCKETS 32
/* The disks the per-thread arrays of stage E hold (at least the shape's): the GPU build is
 * compiled for the shape's size class (-DRSA_LOCAL_DISKS=4, 16 or 64), since arrays of 64
 * entries make a 2.6 KB stack frame per thread, which the driver reserves for every resident
 * thread of the device. The host build keeps RSA_MAX_DISKS. */
#ifndef RSA_LOCAL_DISKS
#define RSA_LOCAL_DISKS RSA_MAX_DISKS
#endif

/* A placed or candidate shape ("figure" in the thesis code): centre and orientation. What became
 * of a candidate is kept beside it, in a status array (RSA_CANDIDATE_*), so the candidate itself
 * stays intact for stage C and for pictures. */
typedef struct Figure {
#if RSA_CELL_RELATIVE
    /* the neighbour-grid cell (cy * cells_x + cx); x, y, angle are fractions (rsa.h, real) */
    uint32_t cell;
#endif
    real x, y, angle;
} Figure;

/* A voxel: the lower corner of a box in (x, y, angle). Voxels come in at most two sizes, held in
 * Params: the first `fine_voxels` of the array have the fine size (voxel_side, voxel_angle), the
 * rest twice that in every split dimension (they are left from a split the voxel cap cut
 * short). So the box needs no size of its own. */
typedef struct Voxel {
#if RSA_CELL_RELATIVE
    uint32_t cell;
#endif
    real x, y, angle;
} Voxel;

/* Everything a kernel needs besides the arrays. Passed by value to every launch. */
typedef struct Params {
    /* the polydisk, centred on its minimal enclosing circle */
    uint32_t disk_count;
    uint32_t cells_x;
    uint32_t cells_y;
    /* capacity of one neighbour-grid cell (shapes whose centre lies in it) */
    uint32_t cell_capacity;
    /* stage E tests voxels only against figures from this index on: a voxel that was not split
     * has already been tested against every older figure (cell lists are in index order) */
    uint32_t first_figure;
    /* voxels [0, fine_voxels) have the fine size, the rest are twice as large (see Voxel) */
    uint32_t fine_voxels;
    /* 0 while splits pay: the thesis's single-figure test only. Above 0, stage E also removes
     * a voxel that two or three figures cover together, and from 2 on tests its sub-voxels
     * cover_depth - 1 levels down (pipeline.rs, cover_depth); see rsa_voxel_covered */
    uint32_t cover_depth;
    /* 1: a split halves the angle too (8 children); 0: the shape looks the same at every angle
     * (a centred disk, concentric disks), so the angle is never split (4 children) */
    uint32_t split_angle;
    /* RSA_BOUNDARY_*: what lies beyond the box's edges (--boundary). One value for every item of
     * a launch, so its branches cost the periodic packings nothing they could measure */
    uint32_t boundary;
    /* the disks in the order of disk_x (ties in any order): the pair tests of stages B and E look
     * at a figure's disks in a window of x around each disk of the other shape (geometry.h,
     * rsa_window_start) */
    uint32_t disk_by_x[RSA_MAX_DISKS];
    /* where in x order a window's search starts: bucket b of [first x, last x] in RSA_X_BUCKETS
     * (b = (x - first x) * disk_x_buckets_per_length), near the first disk beyond its start; the
     * search then steps to the exact place, so the table only saves steps */
    uint32_t disk_x_bucket[RSA_X_BUCKETS + 1];
    real disk_x[RSA_MAX_DISKS];
    real disk_y[RSA_MAX_DISKS];
    real disk_r[RSA_MAX_DISKS];
    /* polar form of the disk centres (distance from the origin, direction), for the voxel test */
    real disk_distance[RSA_MAX_DISKS];
    real disk_direction[RSA_MAX_DISKS];
    /* radius of the minimal enclosing circle */
    real enclosing_radius;
    /* the largest disk radius, and the lowest and highest disk centre across the shape's own
     * axis (disk_y): the windows' reach and band */
    real disk_r_max;
    real disk_y_low;
    real disk_y_high;
    /* the widest gap between neighbours in x order (disk_x[disk_by_x[k + 1]] - disk_x[disk_by_x[k]]):
     * a window of x wider than it that meets [first x, last x] holds a disk (rsa_window_meets) */
    real disk_x_gap;
    real disk_x_first;
    real disk_x_buckets_per_length;
    real cell_size;
    real world_x;
    real world_y;
    /* angles are drawn in [0, angle_range): 2 pi over the shape's rotational symmetry */
    real angle_range;
    /* current fine voxel size: spatial side and angular side (cell-relative build: as fractions
     * of cell_size and of angle_range) */
    real voxel_side;
    real voxel_angle;
    /* What covers rounding (both 0 in the double build). Overlap tests reject two disks whose
     * centres are closer than r_i + r_j + overlap_margin: the single build's packings are its
     * shapes widened by that much, so they are overlap-free when checked in double. Stage E
     * removes a voxel when every shape in it comes closer than r_i + r_j + voxel_margin to a
     * figure. voxel_margin is above overlap_margin by more than the two tests' rounding, so a
     * voxel that stage E cannot remove always holds positions the overlap test accepts (a run
     * never stalls on voxels it can neither fill nor remove), and below twice it by as much, so
     * no voxel is removed that holds a position clear of every figure by 2 overlap_margin, the
     * clearance `polyrsa check` asks of an f32 run's probe trials: saturation stays true. */
    real overlap_margin;
    real voxel_margin;
    uint64_t seed;
} Params;

/* Params.boundary. Periodic: the box tiles the plane, distances are minimum images. Free (RSA3D's
 * boundaryConditions = free): a shape's centre lies in the box, nothing lies beyond its edges, and
 * a shape may stick out of them. Wall: every disk of a shape lies inside the box. */
#define RSA_BOUNDARY_PERIODIC 0u
#define RSA_BOUNDARY_FREE 1u
#define RSA_BOUNDARY_WALL 2u

/* What became of a candidate (the status array beside the candidates). */
#define RSA_CANDIDATE_REJECTED_EXISTING 0u /* stage B: overlaps a placed figure */
#define RSA_CANDIDATE_UNDECIDED 1u         /* survived B; stage C not done with it yet */
#define RSA_CANDIDATE_ACCEPTED 2u          /* placed */
#define RSA_CANDIDATE_REJECTED_NEW 3u      /* stage C: overlaps an earlier accepted candidate */

/* Error flags a device-resident stage raises (counters[RSA_COUNTER_ERROR]). */
#define RSA_ERROR_CELL_FULL 1u

/* The words the device pipeline's host reads back per iteration, in one counter array, with one
 * copy and one wait at the end of the iteration (a second only when stage C needed more rounds
 * than the host launched ahead). The kernels write them, or they are copied there from the
 * scans' totals. */
#define RSA_COUNTER_UNDECIDED 0u   /* candidates still undecided after the last round of stage C */
#define RSA_COUNTER_ERROR 1u       /* RSA_ERROR_* flags */
#define RSA_COUNTER_ACCEPTED 2u    /* candidates stage C accepted */
#define RSA_COUNTER_KEPT 3u        /* voxels left after stage E */
#define RSA_COUNTER_KEPT_FINE 4u   /* ... and the fine ones among them */
#define RSA_COUNTER_SPLIT_BEGIN 5u /* this iteration's split [begin, end), empty for none ... */
#define RSA_COUNTER_SPLIT_END 6u
#define RSA_COUNTER_COVER_DEPTH 7u /* ... and stage E's cover depth, as rsa_decide_split chose */
#define RSA_COUNTER_ROUNDS_MORE 8u /* rounds of stage C after the first that had work to do */
#define RSA_COUNTERS 9u

#endif
