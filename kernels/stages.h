/* One per-item function per parallel stage of the thesis pipeline (chapter 3). Each is free of
 * block-level features, so stages.cu runs it once per CUDA thread and cpu.c once per loop index,
 * with identical results. */
#ifndef POLYRSA_STAGES_H
#define POLYRSA_STAGES_H

#include "rsa.h"
#include "philox.h"
#include "geometry.h"

/* Stage A: candidate `item` of `iteration`: a voxel drawn uniformly, then (x, y, angle) uniformly
 * inside it. All voxels have the same size, so this is uniform over the voxels' union. */
RSA_HOSTDEVICE void rsa_generate_candidate(const Params *p, const Voxel *voxels,
                                           uint32_t voxel_count, uint64_t iteration,
                                           uint32_t item, Figure *candidate)
{
    PhiloxBlock first = rsa_random_block(p->seed, iteration, item, 0);
    PhiloxBlock second = rsa_random_block(p->seed, iteration, item, 1);
    uint32_t index = (uint32_t)(rsa_uniform(first.v[0], first.v[1]) * (real)voxel_count);
    if (index >= voxel_count) index = voxel_count - 1;
    const Voxel *voxel = &voxels[index];
    real x = voxel->x + rsa_uniform(first.v[2], first.v[3]) * p->voxel_side;
    real y = voxel->y + rsa_uniform(second.v[0], second.v[1]) * p->voxel_side;
    real angle = voxel->angle + rsa_uniform(second.v[2], second.v[3]) * p->voxel_angle;
    /* rounding can land a coordinate exactly on the far edge of the world */
    if (x >= p->world_x) x -= p->world_x;
    if (y >= p->world_y) y -= p->world_y;
    if (angle >= p->angle_range) angle -= p->angle_range;
    candidate->x = x;
    candidate->y = y;
    candidate->angle = angle;
}

/* Stage B: reject the candidate if it overlaps a placed figure in the 3x3 cells around it. */
RSA_HOSTDEVICE void rsa_reject_candidate(const Params *p, const Figure *figures,
                                         const uint32_t *cell_counts,
                                         const uint32_t *cell_entries, Figure *candidate)
{
    uint32_t home = rsa_cell_of(p, candidate->x, candidate->y);
    for (int k = 0; k < 9; ++k) {
        uint32_t cell = rsa_neighbour_cell(p, home, k);
        uint32_t count = cell_counts[cell];
        const uint32_t *entries = cell_entries + (uint64_t)cell * p->cell_capacity;
        for (uint32_t e = 0; e < count; ++e) {
            if (rsa_figures_overlap(p, candidate, &figures[entries[e]])) {
                candidate->x = -1.0;
                candidate->y = -1.0;
                candidate->angle = -1.0;
                return;
            }
        }
    }
}

/* Stage D: voxel `index` of `in` becomes the eight voxels 8*index .. 8*index+7 of `out`, halved
 * in x, y and angle; p->voxel_side and p->voxel_angle are the sizes before the split. Children
 * keep their parent's place in the order, so squash order (and the random stream) is stable. */
RSA_HOSTDEVICE void rsa_split_voxel(const Params *p, const Voxel *in, uint32_t index, Voxel *out)
{
    real half_side = 0.5 * p->voxel_side;
    real half_angle = 0.5 * p->voxel_angle;
    const Voxel parent = in[index];
    for (uint32_t k = 0; k < 8; ++k) {
        Voxel child;
        child.x = parent.x + ((k & 1u) ? half_side : 0.0);
        child.y = parent.y + ((k & 2u) ? half_side : 0.0);
        child.angle = parent.angle + ((k & 4u) ? half_angle : 0.0);
        out[(uint64_t)index * 8u + k] = child;
    }
}

/* Stage E (mark): 1 when a single placed figure near the voxel overlaps every shape that could be
 * placed in it, so the voxel can never again hold a successful insertion. */
RSA_HOSTDEVICE uint8_t rsa_voxel_rejected(const Params *p, const Voxel *voxel,
                                          const Figure *figures, const uint32_t *cell_counts,
                                          const uint32_t *cell_entries)
{
    /* the range boxes cost four sin/cos per disk: computed only once a figure is near enough */
    DiskRange ranges[RSA_MAX_DISKS];
    uint32_t usable[RSA_MAX_DISKS];
    uint32_t usable_count = 0;
    int ranges_ready = 0;
    uint32_t home = rsa_cell_of(p, voxel->x + 0.5 * p->voxel_side, voxel->y + 0.5 * p->voxel_side);
    for (int k = 0; k < 9; ++k) {
        uint32_t cell = rsa_neighbour_cell(p, home, k);
        uint32_t count = cell_counts[cell];
        const uint32_t *entries = cell_entries + (uint64_t)cell * p->cell_capacity;
        /* newest first, down to the first figure not yet tested against this voxel */
        for (uint32_t e = count; e-- > 0;) {
            if (entries[e] < p->first_figure) break;
            const Figure *figure = &figures[entries[e]];
            real fx, fy;
            if (!rsa_figure_near_voxel(p, voxel, figure, &fx, &fy)) continue;
            if (!ranges_ready) {
                for (uint32_t i = 0; i < p->disk_count; ++i) ranges[i] = rsa_disk_range(p, voxel, i);
                usable_count = rsa_usable_disks(p, ranges, usable);
                ranges_ready = 1;
            }
            if (usable_count == 0) return 0;
            if (rsa_voxel_blocked_at(p, ranges, usable, usable_count, fx, fy, figure->angle)) return 1;
        }
    }
    return 0;
}

#endif
