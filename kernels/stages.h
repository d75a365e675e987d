/* One per-item function per parallel stage of the thesis pipeline (chapter 3). Each is free of
 * block-level features, so stages.cu runs it once per CUDA thread and cpu.c once per loop index,
 * with identical results. */
#ifndef POLYRSA_STAGES_H
#define POLYRSA_STAGES_H

#include "rsa.h"
#include "philox.h"
#include "geometry.h"

/* Atomics and relaxed loads/stores for the few per-item functions that share words between items
 * (stage C's status array, the bucket and cell counters). The host build uses the compiler's
 * builtins, so the CPU emulation runs the same functions on all cores. */
#if defined(__CUDACC__) || defined(__CUDACC_RTC__)
#define RSA_ATOMIC_ADD(pointer, value) atomicAdd((pointer), (value))
#define RSA_LOAD(pointer) (*(volatile const uint32_t *)(pointer))
#define RSA_STORE(pointer, value) (*(volatile uint32_t *)(pointer) = (value))
#else
#define RSA_ATOMIC_ADD(pointer, value) __atomic_fetch_add((pointer), (value), __ATOMIC_RELAXED)
#define RSA_LOAD(pointer) __atomic_load_n((pointer), __ATOMIC_RELAXED)
#define RSA_STORE(pointer, value) __atomic_store_n((pointer), (value), __ATOMIC_RELAXED)
#endif

/* Stage A: candidate `item` of `iteration`: a voxel drawn in proportion to its volume (a coarse
 * voxel weighs as much as the fine ones it would split into), then (x, y, angle) uniformly
 * inside it. So the candidates are uniform over the voxels' union. */
RSA_HOSTDEVICE void rsa_generate_candidate(const Params *p, const Voxel *voxels,
                                           uint32_t voxel_count, uint64_t iteration,
                                           uint32_t item, Figure *candidate)
{
    PhiloxBlock first = rsa_random_block(p->seed, iteration, item, 0);
    PhiloxBlock second = rsa_random_block(p->seed, iteration, item, 1);
    uint64_t fine = p->fine_voxels < voxel_count ? p->fine_voxels : voxel_count;
    uint64_t children = rsa_children(p);
    uint64_t weight = fine + children * (voxel_count - fine);
    uint64_t drawn = rsa_uniform_below(first.v[0], first.v[1], weight);
    uint32_t index = (uint32_t)(drawn < fine ? drawn : fine + (drawn - fine) / children);
    VoxelBox box = rsa_voxel_box(p, voxels, index);
#if RSA_CELL_RELATIVE
    /* a lattice point of the voxel (rsa_lattice_offset): fractions of its cell in [0, 1) */
    real x = box.x + rsa_lattice_offset(first.v[2], box.side);
    real y = box.y + rsa_lattice_offset(second.v[0], box.side);
    real angle = box.angle + rsa_lattice_offset(second.v[2], box.angle_width);
    candidate->cell = box.cell;
#else
    real x = box.x + rsa_uniform(first.v[2], first.v[3]) * box.side;
    real y = box.y + rsa_uniform(second.v[0], second.v[1]) * box.side;
    real angle = box.angle + rsa_uniform(second.v[2], second.v[3]) * box.angle_width;
    /* rounding can land a coordinate exactly on the far edge of the world */
    if (x >= p->world_x) x -= p->world_x;
    if (y >= p->world_y) y -= p->world_y;
    if (angle >= p->angle_range) angle -= p->angle_range;
#endif
    candidate->x = x;
    candidate->y = y;
    candidate->angle = angle;
}

/* Does a placed figure from `first_figure` on, in the 3x3 cells around the candidate, overlap it?
 * Cells list figures in placement order, so each list is walked from its newest end down to the
 * first older one. (Overlap tests always pass the newer figure first, so every stage rounds
 * alike.) Stage B asks it of every figure; host stage C of the figures of its own batch. */
RSA_HOSTDEVICE int rsa_overlaps_placed(const Params *p, const Figure *figures,
                                       const uint32_t *cell_counts, const uint32_t *cell_entries,
                                       const Figure *candidate, uint32_t first_figure)
{
    uint32_t home = rsa_figure_cell(p, candidate);
    for (int k = 0; k < 9; ++k) {
        uint32_t cell = rsa_neighbour_cell(p, home, k);
        const uint32_t *entries = cell_entries + (uint64_t)cell * p->cell_capacity;
        for (uint32_t e = cell_counts[cell]; e-- > 0;) {
            if (entries[e] < first_figure) break;
            if (rsa_figures_overlap(p, candidate, &figures[entries[e]])) return 1;
        }
    }
    return 0;
}

/* Stage B: the candidate's status after testing it against the placed figures around it. */
RSA_HOSTDEVICE uint32_t rsa_reject_candidate(const Params *p, const Figure *figures,
                                             const uint32_t *cell_counts,
                                             const uint32_t *cell_entries, const Figure *candidate)
{
    return rsa_overlaps_placed(p, figures, cell_counts, cell_entries, candidate, 0)
               ? RSA_CANDIDATE_REJECTED_EXISTING
               : RSA_CANDIDATE_UNDECIDED;
}

/* ---- Stage C on the device: the thesis's sequential rule, decided in parallel rounds. ----
 * A candidate that survived B is accepted if and only if no earlier accepted candidate of the
 * batch overlaps it. The survivors are bucketed by cell (a hash of the cell: a bucket may hold
 * several cells, which costs only extra distance tests). In each round an undecided candidate
 * looks at its earlier neighbours: one accepted and overlapping rejects it; when every
 * overlapping one is rejected, it is accepted. The earliest undecided candidate is always
 * decided, so the rounds end, and conflicts are sparse, so there are few. The result equals
 * host stage C bit for bit. */

/* Fibonacci hashing of a cell index into 2^bits buckets. */
RSA_HOSTDEVICE uint32_t rsa_cell_bucket(uint32_t cell, uint32_t bucket_bits)
{
    return (uint32_t)(cell * 2654435761u) >> (32u - bucket_bits);
}

RSA_HOSTDEVICE uint32_t rsa_candidate_bucket(const Params *p, const Figure *candidate,
                                             uint32_t bucket_bits)
{
    return rsa_cell_bucket(rsa_figure_cell(p, candidate), bucket_bits);
}

/* One round for candidate `item`: returns 1 while it stays undecided. Reads of other items'
 * statuses may see this round's or the last round's value; both are true facts, so the
 * outcome does not depend on timing. */
RSA_HOSTDEVICE uint32_t rsa_resolve_candidate(const Params *p, const Figure *candidates,
                                              uint32_t *status, const uint32_t *bucket_start,
                                              const uint32_t *bucket_entries,
                                              uint32_t bucket_bits, uint32_t item)
{
    if (RSA_LOAD(&status[item]) != RSA_CANDIDATE_UNDECIDED) return 0;
    const Figure *candidate = &candidates[item];
    uint32_t home = rsa_figure_cell(p, candidate);
    uint32_t pending = 0;
    for (int k = 0; k < 9; ++k) {
        uint32_t bucket = rsa_cell_bucket(rsa_neighbour_cell(p, home, k), bucket_bits);
        for (uint32_t e = bucket_start[bucket]; e < bucket_start[bucket + 1]; ++e) {
            uint32_t earlier = bucket_entries[e];
            if (earlier >= item) continue;
            uint32_t fate = RSA_LOAD(&status[earlier]);
            if (fate == RSA_CANDIDATE_REJECTED_NEW) continue;
            if (!rsa_figures_overlap(p, candidate, &candidates[earlier])) continue;
            if (fate == RSA_CANDIDATE_ACCEPTED) {
                RSA_STORE(&status[item], RSA_CANDIDATE_REJECTED_NEW);
                return 0;
            }
            pending = 1;
        }
    }
    if (!pending) RSA_STORE(&status[item], RSA_CANDIDATE_ACCEPTED);
    return pending;
}

/* An accepted candidate joins the figures at figure_count + rank (rank: the number of accepted
 * candidates before it, from a scan), with its attempt number in the batch (1-based; the host
 * turns it into the dimensionless placement time, in double whatever the kernels' precision),
 * and takes the grid slot after
 * the cell's old figures and the earlier new ones in the same cell: every cell list is in index
 * order, as host stage C builds it. The cell counts are raised afterwards (rsa_count_placed).
 * A full cell raises RSA_ERROR_CELL_FULL instead of dropping the figure. */
RSA_HOSTDEVICE void rsa_place_candidate(const Params *p, const Figure *candidates,
                                        const uint32_t *status, const uint32_t *rank,
                                        const uint32_t *bucket_start,
                                        const uint32_t *bucket_entries, uint32_t bucket_bits,
                                        uint32_t figure_count, uint32_t item, Figure *figures,
                                        uint32_t *attempts,
                                        const uint32_t *cell_counts, uint32_t *cell_entries,
                                        uint32_t *error)
{
    if (status[item] != RSA_CANDIDATE_ACCEPTED) return;
    const Figure *candidate = &candidates[item];
    uint32_t index = figure_count + rank[item];
    figures[index] = *candidate;
    attempts[index] = item + 1u;
    uint32_t cell = rsa_figure_cell(p, candidate);
    uint32_t bucket = rsa_cell_bucket(cell, bucket_bits);
    uint32_t before = 0;
    for (uint32_t e = bucket_start[bucket]; e < bucket_start[bucket + 1]; ++e) {
        uint32_t other = bucket_entries[e];
        if (other < item && status[other] == RSA_CANDIDATE_ACCEPTED &&
            rsa_figure_cell(p, &candidates[other]) == cell)
            ++before;
    }
    uint32_t slot = cell_counts[cell] + before;
    if (slot >= p->cell_capacity) {
        RSA_STORE(error, RSA_ERROR_CELL_FULL);
        return;
    }
    cell_entries[(uint64_t)cell * p->cell_capacity + slot] = index;
}

RSA_HOSTDEVICE void rsa_count_placed(const Params *p, const Figure *candidates,
                                     const uint32_t *status, uint32_t item, uint32_t *cell_counts)
{
    if (status[item] != RSA_CANDIDATE_ACCEPTED) return;
    RSA_ATOMIC_ADD(&cell_counts[rsa_figure_cell(p, &candidates[item])], 1u);
}

/* Stage D of the thesis pipeline: the voxels [split_begin, split_end) become C = rsa_children
 * each; the others keep their place. Output position of voxel `index`: itself before the range,
 * split_begin + C (index - split_begin) + k inside it, index + (C - 1) (split_end - split_begin)
 * after it. p describes the voxels before the split. */
RSA_HOSTDEVICE void rsa_split_voxel(const Params *p, const Voxel *in, uint32_t index,
                                    uint32_t split_begin, uint32_t split_end, Voxel *out)
{
    uint32_t children = rsa_children(p);
    if (index < split_begin) {
        out[index] = in[index];
    } else if (index >= split_end) {
        out[(uint64_t)index + (children - 1u) * (uint64_t)(split_end - split_begin)] = in[index];
    } else {
        VoxelBox parent = rsa_voxel_box(p, in, index);
        uint64_t first = split_begin + children * (uint64_t)(index - split_begin);
        for (uint32_t k = 0; k < children; ++k) {
            VoxelBox child = rsa_voxel_child(p, parent, k);
            out[first + k] = rsa_voxel_of(&child);
        }
    }
}

/* Stage E (test): 1 when a single placed figure near the voxel overlaps every shape that could be
 * placed in it, so the voxel can never again hold a successful insertion. Only figures from
 * `first_figure` on are tried: a voxel already tested against the older ones passed them. */
RSA_HOSTDEVICE uint8_t rsa_voxel_rejected(const Params *p, const VoxelBox *box,
                                          const Figure *figures, const uint32_t *cell_counts,
                                          const uint32_t *cell_entries, uint32_t first_figure)
{
#if RSA_CELL_RELATIVE
    /* A voxel of the finest side holds one lattice position, its corner (rsa_lattice_offset):
     * it goes exactly when the overlap test rejects that position, as stage B would. (The
     * bounds below, conservative by the margins, could leave such a voxel for ever.) */
    const int finest = rsa_box_finest(p, box);
    Figure corner;
    corner.cell = box->cell;
    corner.x = box->x;
    corner.y = box->y;
    corner.angle = box->angle;
#endif
    /* the range boxes cost four sin/cos per disk: computed only once a figure is near enough */
    DiskRange ranges[RSA_MAX_DISKS];
    uint32_t usable[RSA_MAX_DISKS];
    uint32_t usable_count = 0;
    int ranges_ready = 0;
    uint32_t home = rsa_box_cell(p, box);
    for (int k = 0; k < 9; ++k) {
        uint32_t cell = rsa_neighbour_cell(p, home, k);
        uint32_t count = cell_counts[cell];
        const uint32_t *entries = cell_entries + (uint64_t)cell * p->cell_capacity;
        /* newest first, down to the first figure not yet tested against this voxel */
        for (uint32_t e = count; e-- > 0;) {
            if (entries[e] < first_figure) break;
            const Figure *figure = &figures[entries[e]];
#if RSA_CELL_RELATIVE
            if (finest) {
                if (rsa_figures_overlap(p, &corner, figure)) return 1;
                continue;
            }
#endif
            real fx, fy;
            if (!rsa_figure_near_voxel(p, box, figure, &fx, &fy)) continue;
            if (!ranges_ready) {
                for (uint32_t i = 0; i < p->disk_count; ++i) ranges[i] = rsa_disk_range(p, box, i);
                usable_count = rsa_usable_disks(p, ranges, usable);
                ranges_ready = 1;
            }
            if (usable_count == 0) return 0;
            if (rsa_voxel_blocked_at(p, ranges, usable, usable_count, fx, fy, figure)) return 1;
        }
    }
    return 0;
}

/* Stage E with the union of nearby figures. The single-figure test is conservative by about a
 * voxel's size, so where the voxel cap stops the splits, voxels that several figures cover
 * together would stay for ever. So a voxel is also removed when every sub-voxel, down to
 * p->cover_depth levels of halving, is blocked by one figure (any figure; different ones for
 * different sub-voxels): their union covers it, and no insertion can ever succeed in it. This
 * never removes free space. Depth first, stopping at the first sub-voxel left uncovered at the
 * deepest level. */
RSA_HOSTDEVICE uint8_t rsa_voxel_covered(const Params *p, const VoxelBox *box,
                                         const Figure *figures, const uint32_t *cell_counts,
                                         const uint32_t *cell_entries, uint32_t first_figure)
{
    if (rsa_voxel_rejected(p, box, figures, cell_counts, cell_entries, first_figure)) return 1;
    uint32_t depth = p->cover_depth < RSA_MAX_COVER_DEPTH ? p->cover_depth : RSA_MAX_COVER_DEPTH;
    if (depth == 0 || rsa_box_finest(p, box)) return 0;
    VoxelBox parents[RSA_MAX_COVER_DEPTH];
    uint32_t next[RSA_MAX_COVER_DEPTH];
    uint32_t level = 0;
    parents[0] = *box;
    next[0] = 0;
    for (;;) {
        if (next[level] == rsa_children(p)) {
            if (level == 0) return 1;
            --level;
            continue;
        }
        VoxelBox child = rsa_voxel_child(p, parents[level], next[level]++);
        if (rsa_voxel_rejected(p, &child, figures, cell_counts, cell_entries, 0)) continue;
        /* a finest child was decided exactly: its position is free */
        if (level + 1 == depth || rsa_box_finest(p, &child)) return 0;
        ++level;
        parents[level] = child;
        next[level] = 0;
    }
}

/* Stage D and E fused (device pipeline): voxel `index` is split if it lies in [split_begin,
 * split_end), and its children are tested before anything is written; otherwise it is tested
 * against the figures from p->first_figure on. Returns the bit mask of what survives (bit k:
 * child k; bit 0 alone for an unsplit voxel). The survivors' count, scanned, gives where
 * rsa_write_voxels puts them: the same order as split, then squash. */
RSA_HOSTDEVICE uint32_t rsa_split_and_reject_voxel(const Params *p, const Voxel *voxels,
                                                   uint32_t index, uint32_t split_begin,
                                                   uint32_t split_end, const Figure *figures,
                                                   const uint32_t *cell_counts,
                                                   const uint32_t *cell_entries)
{
    VoxelBox box = rsa_voxel_box(p, voxels, index);
    if (index < split_begin || index >= split_end)
        return rsa_voxel_covered(p, &box, figures, cell_counts, cell_entries, p->first_figure) ? 0u : 1u;
    uint32_t keep = 0;
    for (uint32_t k = 0; k < rsa_children(p); ++k) {
        VoxelBox child = rsa_voxel_child(p, box, k);
        if (!rsa_voxel_covered(p, &child, figures, cell_counts, cell_entries, 0)) keep |= 1u << k;
    }
    return keep;
}

RSA_HOSTDEVICE uint32_t rsa_mask_count(uint32_t mask)
{
    uint32_t count = 0;
    for (; mask; mask &= mask - 1u) ++count;
    return count;
}

/* Writes voxel `index`'s survivors (its `keep` mask from rsa_split_and_reject_voxel) from
 * out[offset] on, children in k order. */
RSA_HOSTDEVICE void rsa_write_voxels(const Params *p, const Voxel *voxels, uint32_t index,
                                     uint32_t split_begin, uint32_t split_end, uint32_t keep,
                                     uint32_t offset, Voxel *out)
{
    if (keep == 0) return;
    if (index < split_begin || index >= split_end) {
        out[offset] = voxels[index];
        return;
    }
    VoxelBox parent = rsa_voxel_box(p, voxels, index);
    for (uint32_t k = 0; k < rsa_children(p); ++k) {
        if (!(keep & (1u << k))) continue;
        VoxelBox child = rsa_voxel_child(p, parent, k);
        out[offset++] = rsa_voxel_of(&child);
    }
}

#endif
