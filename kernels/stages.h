/* One per-item function per parallel stage of both pipelines: the thesis's stages (chapter 3)
 * and the device pipeline's stage C, grid insertion and fused D + E. Each is free of block-level
 * features, so the kernel table (kernels.h) runs it once per CUDA thread (stages.cu) and once per
 * loop index (cpu.c), with identical results. */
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

/* The placed figures listed in one neighbour-grid cell: `count` indices, in placement order. */
typedef struct CellList {
    const uint32_t *entries;
    uint32_t count;
} CellList;

/* The list of the k-th cell (0..8) around `home` (rsa_neighbour_cell). */
RSA_HOSTDEVICE CellList rsa_neighbour_list(const Params *p, const uint32_t *cell_counts,
                                           const uint32_t *cell_entries, uint32_t home, int k)
{
    uint32_t cell = rsa_neighbour_cell(p, home, k);
    CellList list;
    list.entries = cell_entries + (uint64_t)cell * p->cell_capacity;
    list.count = cell_counts[cell];
    return list;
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
        CellList list = rsa_neighbour_list(p, cell_counts, cell_entries, home, k);
        for (uint32_t e = list.count; e-- > 0;) {
            if (list.entries[e] < first_figure) break;
            if (rsa_figures_overlap(p, candidate, &figures[list.entries[e]])) return 1;
        }
    }
    return 0;
}

/* Stage B: the candidate's status after testing it against the box's walls (a wall boundary) and
 * the placed figures around it. */
RSA_HOSTDEVICE uint32_t rsa_reject_candidate(const Params *p, const Figure *figures,
                                             const uint32_t *cell_counts,
                                             const uint32_t *cell_entries, const Figure *candidate)
{
    return rsa_outside_wall(p, candidate) ||
                   rsa_overlaps_placed(p, figures, cell_counts, cell_entries, candidate, 0)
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
 * candidates before it, from a scan), with its index in the batch (the host turns it into the
 * dimensionless placement time, in double whatever the kernels' precision: pipeline.rs,
 * IterationPlan::placement_time), and takes the grid slot after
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
    attempts[index] = item;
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
    /* a wall removes a box as a figure does (never for the other boundaries: one branch) */
    if (rsa_box_outside_wall(p, box)) return 1;
    /* the range boxes cost four sin/cos per direction of the disks from the centre: computed only
     * once a figure is near enough */
    VoxelDisks disks;
    int ranges_ready = 0;
    uint32_t home = rsa_box_cell(p, box);
    for (int k = 0; k < 9; ++k) {
        CellList list = rsa_neighbour_list(p, cell_counts, cell_entries, home, k);
        /* newest first, down to the first figure not yet tested against this voxel */
        for (uint32_t e = list.count; e-- > 0;) {
            if (list.entries[e] < first_figure) break;
            const Figure *figure = &figures[list.entries[e]];
#if RSA_CELL_RELATIVE
            if (finest) {
                if (rsa_figures_overlap(p, &corner, figure)) return 1;
                continue;
            }
#endif
            real fx, fy;
            if (!rsa_figure_near_voxel(p, box, figure, &fx, &fy)) continue;
            if (!ranges_ready) {
                rsa_voxel_disks(p, box, &disks);
                ranges_ready = 1;
            }
            if (disks.usable_count == 0) return 0;
            if (rsa_voxel_blocked_by(p, &disks, fx, fy, figure)) return 1;
        }
    }
    return 0;
}

/* ---- Stage E, the union of several figures ----
 * Where the exclusion zones of two or three figures meet along a curve, their union covers a
 * sliver that no single figure covers, and the subdivision of rsa_voxel_covered resolves it only
 * at a voxel side of about the sliver's depth (config5 seed 5063 at 20^2: 15 splits without an
 * insertion, to 890,000 voxels). A certificate decides such a box at once: every disk pair
 * (figure F's disk j, the virtual shape's disk i) gives
 *     psi(p) = (|c_i(p) - f_j|^2 - R^2) / 2R,    R = r_i + r_j (+ voxel_margin),
 * negative exactly where the pair overlaps. For the box centre p0 and any p = p0 + (dx, dy, t) in
 * the box, with q = c_i(p0) - f_j and m = the rotated offset of disk i, the expansion
 *     c_i(p) - c_i(p0) = D = (dx, dy) + sin t J m + (cos t - 1) m
 * is exact, and so is psi(p) = psi(p0) + q.D / R + |D|^2 / 2R. With |sin t| <= |t|,
 * |cos t - 1| <= t^2 / 2 and |D| <= sqrt(2) h + |m| a (h, a: the box's half side and half angle),
 *     psi(p) <= psi(p0) + (q/R).(dx, dy) + t (q.Jm)/R + rest,
 *     rest = |q.m| a^2 / 2R + (sqrt(2) h + |m| a)^2 / 2R.
 * The minimum of some terms is at most any weighted mean of them (weights >= 0 summing to 1), and
 * the weighted mean's linear part is bounded by |sum w q_x/R| h + |sum w q_y/R| h +
 * |sum w (q.Jm)/R| a: where two or three zones meet, their gradients nearly cancel, and the bound
 * is negative on a box of about the square root of the sliver's depth. A box whose bound is
 * below -eps (the rounding of the terms) holds no position clear of every figure: it goes. The
 * weights tried are the corners of the bound's pieces (a convex piecewise-linear function):
 * single terms, where a pair's component sums cross zero, and where two of a triple's do. */
#define RSA_UNION_TERMS 6

typedef struct UnionTerm {
    real value;  /* psi at the box centre */
    real gx, gy; /* q / R */
    real turn;   /* (q . J m) / R */
    real rest;   /* the second-order bound over the box */
} UnionTerm;

/* Keeps the RSA_UNION_TERMS terms of smallest value at the box centre, in order (n of them so far). */
RSA_HOSTDEVICE void rsa_union_keep(UnionTerm *terms, uint32_t *n, const UnionTerm *t)
{
    uint32_t at = *n < RSA_UNION_TERMS ? (*n)++ : RSA_UNION_TERMS;
    while (at > 0 && terms[at - 1].value > t->value) {
        if (at < RSA_UNION_TERMS) terms[at] = terms[at - 1];
        --at;
    }
    if (at < RSA_UNION_TERMS) terms[at] = *t;
}

/* Is a term positive over the whole box, so no help to the certificate? Its value at the centre
 * less its linear part's reach over the box and `curved`, a bound of the rest of it. */
RSA_HOSTDEVICE int rsa_union_term_positive(const UnionTerm *t, real curved, real half_side,
                                           real half_angle)
{
    return t->value - (rsa_abs(t->gx) + rsa_abs(t->gy)) * half_side -
               rsa_abs(t->turn) * half_angle - curved >=
           RSA_R(0.0);
}

/* The bound of the weighted mean of up to three terms over the box. */
RSA_HOSTDEVICE real rsa_union_bound(const UnionTerm *a, const UnionTerm *b, const UnionTerm *c,
                                    real wa, real wb, real wc, real half_side, real half_angle)
{
    real value = wa * a->value + wb * b->value + wc * c->value;
    real gx = wa * a->gx + wb * b->gx + wc * c->gx;
    real gy = wa * a->gy + wb * b->gy + wc * c->gy;
    real turn = wa * a->turn + wb * b->turn + wc * c->turn;
    real rest = wa * a->rest + wb * b->rest + wc * c->rest;
    return value + (rsa_abs(gx) + rsa_abs(gy)) * half_side + rsa_abs(turn) * half_angle + rest;
}

/* Component k (0: gx, 1: gy, 2: turn) of a term. */
RSA_HOSTDEVICE real rsa_union_component(const UnionTerm *t, int k)
{
    return k == 0 ? t->gx : (k == 1 ? t->gy : t->turn);
}

/* Does some weighting of the terms give a bound below -eps? */
RSA_HOSTDEVICE int rsa_union_certified(const UnionTerm *terms, uint32_t n, real half_side,
                                       real half_angle, real eps)
{
    const real zero = RSA_R(0.0), one = RSA_R(1.0);
    for (uint32_t a = 0; a < n; ++a) {
        const UnionTerm *ta = &terms[a];
        if (rsa_union_bound(ta, ta, ta, one, zero, zero, half_side, half_angle) < -eps) return 1;
        for (uint32_t b = a + 1; b < n; ++b) {
            const UnionTerm *tb = &terms[b];
            for (int k = 0; k < 3; ++k) {
                real ca = rsa_union_component(ta, k), cb = rsa_union_component(tb, k);
                if (ca == cb) continue;
                real w = cb / (cb - ca); /* w ca + (1 - w) cb = 0 */
                if (!(w > zero && w < one)) continue;
                if (rsa_union_bound(ta, tb, tb, w, one - w, zero, half_side, half_angle) < -eps)
                    return 1;
            }
            for (uint32_t c = b + 1; c < n; ++c) {
                const UnionTerm *tc = &terms[c];
                for (int k1 = 0; k1 < 3; ++k1) {
                    for (int k2 = k1 + 1; k2 < 3; ++k2) {
                        /* component k of wa ta + wb tb + (1 - wa - wb) tc vanishes for k1, k2 */
                        real cc1 = rsa_union_component(tc, k1), cc2 = rsa_union_component(tc, k2);
                        real a1 = rsa_union_component(ta, k1) - cc1, b1 = rsa_union_component(tb, k1) - cc1;
                        real a2 = rsa_union_component(ta, k2) - cc2, b2 = rsa_union_component(tb, k2) - cc2;
                        real det = a1 * b2 - a2 * b1;
                        if (det == zero) continue;
                        real wa = (b1 * cc2 - b2 * cc1) / det;
                        real wb = (a2 * cc1 - a1 * cc2) / det;
                        if (!(wa >= zero && wb >= zero && wa + wb <= one)) continue;
                        if (rsa_union_bound(ta, tb, tc, wa, wb, one - wa - wb, half_side,
                                            half_angle) < -eps)
                            return 1;
                    }
                }
            }
        }
    }
    return 0;
}

/* Stage E's certificate for the union of the figures near the box (all of them: old and new
 * figures cover together) and, in a walled box, the walls. Keeps the RSA_UNION_TERMS disk pairs of smallest psi at the centre
 * among those that can be negative somewhere in the box (psi(p) >= psi(p0) minus its linear
 * part's reach), then asks rsa_union_certified. */
RSA_HOSTDEVICE int rsa_voxel_union_blocked(const Params *p, const VoxelBox *box,
                                           const Figure *figures, const uint32_t *cell_counts,
                                           const uint32_t *cell_entries)
{
    const real half = RSA_R(0.5);
    real half_side = half * rsa_length(p, box->side);
    real half_angle = half * rsa_radians(p, box->angle_width);
    real x0 = rsa_length(p, box->x) + half_side, y0 = rsa_length(p, box->y) + half_side;
    real s0, c0;
    rsa_sincos(rsa_radians(p, box->angle) + half_angle, &s0, &c0);
    real reach_d = RSA_R(1.4142135623730951) * half_side; /* >= sqrt(2) h, rounded up */
    reach_d = reach_d + reach_d * RSA_R(1e-6);
    UnionTerm terms[RSA_UNION_TERMS];
    uint32_t n = 0;
    uint32_t home = rsa_box_cell(p, box);
    real widen = p->disk_r_max + p->voxel_margin + rsa_window_slack(p);
    for (int k = 0; k < 9; ++k) {
        CellList list = rsa_neighbour_list(p, cell_counts, cell_entries, home, k);
        for (uint32_t e = 0; e < list.count; ++e) {
            const Figure *figure = &figures[list.entries[e]];
            real fx, fy;
            if (!rsa_figure_near_voxel(p, box, figure, &fx, &fy)) continue;
            real sf, cf;
            rsa_sincos(rsa_radians(p, figure->angle), &sf, &cf);
            for (uint32_t i = 0; i < p->disk_count; ++i) {
                real mx = p->disk_x[i] * c0 - p->disk_y[i] * s0;
                real my = p->disk_x[i] * s0 + p->disk_y[i] * c0;
                real spread = reach_d + p->disk_distance[i] * half_angle;
                /* The test below drops a pair whose bound stays positive over the box; it is
                 * at least (|q|^2 - 2 |q| S - R^2) / 2R with S = sqrt(2) h + |m| (a + a^2 / 2),
                 * positive once |q| >= R + 2 S. So only the disks within R + 2 S of disk i's
                 * centre in either coordinate of the figure's frame are looked at (the same
                 * windows as the single-figure test's, rsa_window_start). */
                real cx = (x0 + mx) - fx, cy = (y0 + my) - fy;
                real along = cx * cf + cy * sf;
                real s = spread + p->disk_distance[i] * half * half_angle * half_angle;
                real reach = p->disk_r[i] + widen + RSA_R(2.0) * s;
                real limit = along + reach;
                for (uint32_t w = rsa_window_start(p, along, cy * cf - cx * sf, reach);
                     w < p->disk_count; ++w) {
                    uint32_t j = p->disk_by_x[w];
                    if (p->disk_x[j] >= limit) break;
                    real qx = (x0 + mx) - (fx + p->disk_x[j] * cf - p->disk_y[j] * sf);
                    real qy = (y0 + my) - (fy + p->disk_x[j] * sf + p->disk_y[j] * cf);
                    real contact = p->disk_r[i] + p->disk_r[j] + p->voxel_margin;
                    UnionTerm t;
                    t.value = (qx * qx + qy * qy - contact * contact) / (RSA_R(2.0) * contact);
                    t.gx = qx / contact;
                    t.gy = qy / contact;
                    t.turn = (qy * mx - qx * my) / contact;
                    real radial = rsa_abs(qx * mx + qy * my) / contact;
                    real curved = radial * half * half_angle * half_angle;
                    if (rsa_union_term_positive(&t, curved, half_side, half_angle)) continue;
                    t.rest = curved + spread * spread / (RSA_R(2.0) * contact);
                    rsa_union_keep(terms, &n, &t);
                }
            }
        }
    }
    if (p->boundary == RSA_BOUNDARY_WALL) {
        /* A wall gives each disk a term per edge: psi = the disk centre's distance to the edge
         * - (r_i + margin), negative exactly past it, and linear in the disk's displacement D
         * (the expansion above): its value at the box centre, -+1 along the edge's normal, the
         * normal's part of J m for the turn, and |m_normal| a^2 / 2 for cos t - 1 (no |D|^2). */
        EdgeDistances e = rsa_edge_distances(p, home, x0, y0);
        for (uint32_t i = 0; i < p->disk_count; ++i) {
            real mx = p->disk_x[i] * c0 - p->disk_y[i] * s0;
            real my = p->disk_x[i] * s0 + p->disk_y[i] * c0;
            real clear = p->disk_r[i] + p->voxel_margin;
            const real one = RSA_R(1.0), zero = RSA_R(0.0);
            const real edge[4] = {e.left + mx, e.right - mx, e.low + my, e.high - my};
            const real gx[4] = {one, -one, zero, zero}, gy[4] = {zero, zero, one, -one};
            const real turn[4] = {-my, my, mx, -mx};
            const real normal[4] = {rsa_abs(mx), rsa_abs(mx), rsa_abs(my), rsa_abs(my)};
            for (int k = 0; k < 4; ++k) {
                UnionTerm t;
                t.value = edge[k] - clear;
                t.gx = gx[k];
                t.gy = gy[k];
                t.turn = turn[k];
                t.rest = normal[k] * half * half_angle * half_angle;
                if (rsa_union_term_positive(&t, t.rest, half_side, half_angle)) continue;
                rsa_union_keep(terms, &n, &t);
            }
        }
    }
    /* the terms' rounding: a few ulps of the coordinates they subtract, squared over 2R */
#if RSA_CELL_RELATIVE
    const real epsilon = RSA_R(1.1920929e-07);
#else
    const real epsilon = RSA_R(2.220446049250313e-16);
#endif
    real scale = rsa_abs(x0) + rsa_abs(y0) + p->cell_size + RSA_R(4.0) * p->enclosing_radius;
    return rsa_union_certified(terms, n, half_side, half_angle, RSA_R(64.0) * epsilon * scale);
}

/* Stage E with the union of nearby figures. The single-figure test is conservative by about a
 * voxel's size, so voxels that several figures cover together would stay for ever where the
 * splits stop paying. With p->cover_depth > 0 a voxel also goes when the certificate for two or
 * three figures together removes it (rsa_voxel_union_blocked); and with cover_depth d > 1
 * (splits the voxel cap refused), when every sub-voxel d - 1 levels of halving down goes by
 * one figure or by the certificate: their union covers it, and no insertion can ever succeed
 * in it. This never removes free space. Depth first, stopping at the first sub-voxel left
 * uncovered at the deepest level. While cover_depth is 0 (splits still pay) the kernels
 * launch the single-figure test alone (rsa_voxel_gone). */
RSA_HOSTDEVICE uint8_t rsa_voxel_covered_together(const Params *p, const VoxelBox *box,
                                                  const Figure *figures,
                                                  const uint32_t *cell_counts,
                                                  const uint32_t *cell_entries,
                                                  uint32_t cover_depth);

RSA_HOSTDEVICE uint8_t rsa_voxel_covered(const Params *p, const VoxelBox *box,
                                         const Figure *figures, const uint32_t *cell_counts,
                                         const uint32_t *cell_entries, uint32_t first_figure,
                                         uint32_t cover_depth)
{
    if (rsa_voxel_rejected(p, box, figures, cell_counts, cell_entries, first_figure)) return 1;
    return rsa_voxel_covered_together(p, box, figures, cell_counts, cell_entries, cover_depth);
}

/* rsa_voxel_covered's part after the single-figure test: the certificate, then the sub-voxels.
 * The cover depth is the iteration's (Params.cover_depth in the thesis pipeline; in the device
 * pipeline rsa_decide_split's, which the device chooses). */
RSA_HOSTDEVICE uint8_t rsa_voxel_covered_together(const Params *p, const VoxelBox *box,
                                                  const Figure *figures,
                                                  const uint32_t *cell_counts,
                                                  const uint32_t *cell_entries,
                                                  uint32_t cover_depth)
{
    if (cover_depth == 0 || rsa_box_finest(p, box)) return 0;
    if (rsa_voxel_union_blocked(p, box, figures, cell_counts, cell_entries)) return 1;
    uint32_t depth = (cover_depth < RSA_MAX_COVER_DEPTH ? cover_depth : RSA_MAX_COVER_DEPTH) - 1u;
    if (depth == 0) return 0;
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
        if (!rsa_box_finest(p, &child) &&
            rsa_voxel_union_blocked(p, &child, figures, cell_counts, cell_entries))
            continue;
        /* a finest child was decided exactly: its position is free */
        if (level + 1 == depth || rsa_box_finest(p, &child)) return 0;
        ++level;
        parents[level] = child;
        next[level] = 0;
    }
}

/* Stage E's verdict on a box: with a cover depth above 0 the union test (rsa_voxel_covered),
 * else the single-figure test it starts with. The GPU has a kernel for each, so that the common
 * case (a constant 0) does not carry the union test's registers (stages.cu). */
RSA_HOSTDEVICE uint8_t rsa_voxel_gone(const Params *p, const VoxelBox *box, const Figure *figures,
                                      const uint32_t *cell_counts, const uint32_t *cell_entries,
                                      uint32_t first_figure, uint32_t cover_depth)
{
    return cover_depth ? rsa_voxel_covered(p, box, figures, cell_counts, cell_entries,
                                           first_figure, cover_depth)
                       : rsa_voxel_rejected(p, box, figures, cell_counts, cell_entries,
                                            first_figure);
}

/* ---- Stage E, a split's children share their parent's figures ----
 * Each child of a split would look for a blocking figure on its own: every figure of the 9 cells,
 * and each of the virtual shape's disks in the figure's frame (rsa_voxel_blocked_at), 8 times
 * over the same figures. A child's positions are among its parent's, so disk i's range box of a
 * child lies in the parent's, and its centre within (hx_i, hy_i), the parent box's half sides, of
 * the parent box's centre: in the figure's frame, within hx_i + hy_i in either coordinate. So a
 * virtual disk that meets a figure's disk in a child's window meets it in the parent's window
 * widened by hx_i + hy_i (and a slack for the rounding), and a figure near a child
 * (rsa_figure_near_voxel) lies within 2R + margin + side / 2 of the parent's centre. The parent
 * lists those figures once, each with the virtual disks that meet one of its disks so, and each
 * child tries only those, with its own near test, range boxes, usable disks and windows. A disk
 * left out meets no disk in the child's window, and a pair outside it cannot block
 * (rsa_voxel_blocked_at), so each child's answer is the one rsa_voxel_rejected gives it. A thin
 * shape's figure crosses the virtual one at a few disks. A list that would overflow is not used:
 * the children then scan the cells themselves. */
#define RSA_PARENT_FIGURES 24

typedef struct ParentFigures {
    uint32_t count;
    uint32_t home; /* the parent's cell: its children's too (rsa_box_cell) */
    uint32_t figure[RSA_PARENT_FIGURES];
    real sine[RSA_PARENT_FIGURES], cosine[RSA_PARENT_FIGURES]; /* of the figure's angle */
    uint64_t disks[RSA_PARENT_FIGURES]; /* bit i: virtual disk i can meet one of its disks */
} ParentFigures;

/* Lists the figures that can block some child of `parent`; 0 when they do not fit (or, in a world
 * so small that two children could see different images of a figure, not tried). */
RSA_HOSTDEVICE int rsa_parent_figures(const Params *p, const VoxelBox *parent,
                                      const Figure *figures, const uint32_t *cell_counts,
                                      const uint32_t *cell_entries, ParentFigures *out)
{
    const real half = RSA_R(0.5);
    real slack = rsa_window_slack(p);
    real side = rsa_length(p, parent->side);
    real near = RSA_R(2.0) * p->enclosing_radius + p->voxel_margin + half * side + slack;
#if !RSA_CELL_RELATIVE
    /* the image of a figure is the same for every child while it is nearer than half the world
     * (the single build's images are chosen by cells, the same for parent and children) */
    if (RSA_R(2.0) * (near + side) >= p->world_x || RSA_R(2.0) * (near + side) >= p->world_y)
        return 0;
#endif
    real centre_x = rsa_length(p, parent->x) + half * side;
    real centre_y = rsa_length(p, parent->y) + half * side;
    /* each disk's range box (rsa_range_at) by its centre and the reach of its widened window */
    struct {
        real x, y, reach;
    } window[RSA_LOCAL_DISKS];
    {
        /* (set at disk 0, where a run of directions always starts; zeroed for the compiler) */
        AngleBounds b = {RSA_R(0.0), RSA_R(0.0), RSA_R(0.0), RSA_R(0.0)};
        real width = rsa_radians(p, parent->angle_width), start = rsa_radians(p, parent->angle);
        real base = p->disk_r_max + p->voxel_margin + RSA_R(2.0) * slack + side;
        for (uint32_t i = 0; i < p->disk_count; ++i) {
            if (rsa_direction_changes(p, i))
                b = rsa_angle_bounds(start + p->disk_direction[i], width);
            real d = half * p->disk_distance[i];
            window[i].x = centre_x + d * (b.cos_min + b.cos_max);
            window[i].y = centre_y + d * (b.sin_min + b.sin_max);
            window[i].reach = p->disk_r[i] + base +
                              d * ((b.cos_max - b.cos_min) + (b.sin_max - b.sin_min));
        }
    }
    uint32_t home = rsa_box_cell(p, parent);
    uint32_t count = 0;
    for (int k = 0; k < 9; ++k) {
        CellList list = rsa_neighbour_list(p, cell_counts, cell_entries, home, k);
        for (uint32_t e = 0; e < list.count; ++e) {
            const Figure *figure = &figures[list.entries[e]];
            real dx, dy;
            rsa_delta_to(p, home, centre_x, centre_y, figure, &dx, &dy);
            if (dx * dx + dy * dy >= near * near) continue;
            real fx = centre_x + dx, fy = centre_y + dy;
            real sf, cf;
            rsa_sincos(rsa_radians(p, figure->angle), &sf, &cf);
            uint64_t meet = 0;
            for (uint32_t i = 0; i < p->disk_count; ++i) {
                real cx = window[i].x - fx, cy = window[i].y - fy;
                real along = cx * cf + cy * sf;
                real across = cy * cf - cx * sf;
                real reach = window[i].reach;
                if (rsa_window_meets(p, along, across, reach)) meet |= (uint64_t)1 << i;
            }
            if (meet == 0) continue;
            if (count == RSA_PARENT_FIGURES) return 0;
            out->figure[count] = list.entries[e];
            out->sine[count] = sf;
            out->cosine[count] = cf;
            out->disks[count] = meet;
            ++count;
        }
    }
    out->count = count;
    out->home = home;
    return 1;
}

/* What the children of one split share as they are tested in turn: the disks' offsets
 * (rsa_disk_offsets) of one angle half, computed for the first of its four children that needs
 * range boxes; and the listed figure and virtual disk that blocked the last child blocked, tried
 * first (siblings are mostly blocked by the same pair, and a child is decided as soon as one
 * pair blocks it, so the order changes no answer). */
typedef struct Siblings {
    DiskRange offset[RSA_LOCAL_DISKS];
    int half; /* the angle half the offsets are for; -1: none yet */
    uint32_t blocked_by; /* 1 + the listed figure's place; 0: none yet */
    uint32_t blocked_disk;
} Siblings;

/* The offsets of child k's angle half. */
RSA_HOSTDEVICE const DiskRange *rsa_sibling_offsets(const Params *p, const VoxelBox *child,
                                                    uint32_t k, Siblings *siblings)
{
    int half = (int)(k >> 2);
    if (siblings->half != half) {
        rsa_disk_offsets(p, child, siblings->offset);
        siblings->half = half;
    }
    return siblings->offset;
}

/* rsa_voxel_rejected(p, child, ..., 0) for child k of the parent that listed `parent`. */
RSA_HOSTDEVICE uint8_t rsa_child_rejected(const Params *p, const VoxelBox *child, uint32_t k,
                                          const Figure *figures, const ParentFigures *parent,
                                          Siblings *siblings)
{
    real fx, fy;
    if (siblings->blocked_by) {
        /* the pair that blocked the last sibling: the same test as below, of one disk */
        uint32_t s = siblings->blocked_by - 1u, i = siblings->blocked_disk;
        if (rsa_figure_near_voxel(p, child, &figures[parent->figure[s]], &fx, &fy)) {
            const DiskRange *offsets = rsa_sibling_offsets(p, child, k, siblings);
            DiskRange range = rsa_range_at(p, child, &offsets[i]);
            if (rsa_disk_usable(p, &range, i) &&
                rsa_disk_blocked_at(p, &range, i, rsa_voxel_reach(p), fx, fy, parent->sine[s],
                                    parent->cosine[s]))
                return 1;
        }
    }
    VoxelDisks disks;
    int ranges_ready = 0;
    for (uint32_t s = 0; s < parent->count; ++s) {
        if (!rsa_figure_near_voxel(p, child, &figures[parent->figure[s]], &fx, &fy)) continue;
        if (!ranges_ready) {
            rsa_voxel_disks_at(p, child, rsa_sibling_offsets(p, child, k, siblings), &disks);
            ranges_ready = 1;
        }
        if (disks.usable_count == 0) return 0;
        uint32_t blocked = rsa_voxel_blocked_at(p, &disks, fx, fy, parent->sine[s],
                                                parent->cosine[s], parent->disks[s]);
        if (blocked) {
            siblings->blocked_by = s + 1u;
            siblings->blocked_disk = blocked - 1u;
            return 1;
        }
    }
    return 0;
}

/* Stage E's verdict on a child of a split (rsa_voxel_gone against every figure), from its
 * parent's figures where it has them. */
RSA_HOSTDEVICE uint8_t rsa_child_gone(const Params *p, const VoxelBox *child, uint32_t k,
                                      const Figure *figures, const uint32_t *cell_counts,
                                      const uint32_t *cell_entries, const ParentFigures *parent,
                                      Siblings *siblings, uint32_t cover_depth)
{
    if (!parent || rsa_box_cell(p, child) != parent->home)
        return rsa_voxel_gone(p, child, figures, cell_counts, cell_entries, 0, cover_depth);
    /* rsa_voxel_rejected's wall test, which the parent's figures leave out */
    if (rsa_box_outside_wall(p, child)) return 1;
    if (rsa_child_rejected(p, child, k, figures, parent, siblings)) return 1;
    return cover_depth ? rsa_voxel_covered_together(p, child, figures, cell_counts, cell_entries,
                                                    cover_depth)
                       : 0;
}

/* Stage D and E fused (device pipeline): voxel `index` is split if it lies in [split_begin,
 * split_end), and its children are tested before anything is written; otherwise it is tested
 * against the figures from p->first_figure on (with `cover_depth`: rsa_voxel_gone). Returns the bit mask
 * of what survives (bit k: child k; bit 0 alone for an unsplit voxel). The survivors' count, scanned, gives where
 * rsa_write_voxels puts them: the same order as split, then squash. */
RSA_HOSTDEVICE uint32_t rsa_split_and_reject_voxel(const Params *p, const Voxel *voxels,
                                                   uint32_t index, uint32_t split_begin,
                                                   uint32_t split_end, const Figure *figures,
                                                   const uint32_t *cell_counts,
                                                   const uint32_t *cell_entries,
                                                   uint32_t cover_depth)
{
    VoxelBox box = rsa_voxel_box(p, voxels, index);
    if (index < split_begin || index >= split_end)
        return rsa_voxel_gone(p, &box, figures, cell_counts, cell_entries, p->first_figure,
                              cover_depth)
                   ? 0u
                   : 1u;
    /* A parent that one of this iteration's figures blocks takes its children with it: each
     * child's positions are among the parent's, so the pair that blocks the parent blocks every
     * child, and the eight tests against every figure are not needed (against the older figures
     * the parent was tested when they were placed). The children's own tests decide the rest. */
    if (rsa_voxel_rejected(p, &box, figures, cell_counts, cell_entries, p->first_figure)) return 0u;
    /* the finest children are decided by the exact overlap test (rsa_voxel_rejected) */
    ParentFigures near;
    near.count = 0;
    near.home = 0;
    VoxelBox first_child = rsa_voxel_child(p, box, 0);
    int shared = !rsa_box_finest(p, &first_child) &&
                 rsa_parent_figures(p, &box, figures, cell_counts, cell_entries, &near);
    Siblings siblings;
    siblings.half = -1;
    siblings.blocked_by = 0;
    siblings.blocked_disk = 0;
    uint32_t keep = 0;
    for (uint32_t k = 0; k < rsa_children(p); ++k) {
        VoxelBox child = rsa_voxel_child(p, box, k);
        if (!rsa_child_gone(p, &child, k, figures, cell_counts, cell_entries, shared ? &near : 0,
                            &siblings, cover_depth))
            keep |= 1u << k;
    }
    return keep;
}

RSA_HOSTDEVICE uint32_t rsa_mask_count(uint32_t mask)
{
    uint32_t count = 0;
    for (; mask; mask &= mask - 1u) ++count;
    return count;
}

/* Stage E of the thesis pipeline for voxel `index`: 1 in `rejected` when it goes. */
RSA_HOSTDEVICE void rsa_reject_voxel(const Params *p, const Voxel *voxels, uint32_t index,
                                     const Figure *figures, const uint32_t *cell_counts,
                                     const uint32_t *cell_entries, uint32_t cover_depth,
                                     uint8_t *rejected)
{
    VoxelBox box = rsa_voxel_box(p, voxels, index);
    rejected[index] = rsa_voxel_gone(p, &box, figures, cell_counts, cell_entries, p->first_figure,
                                     cover_depth);
}

/* Fused D + E for voxel `index`: its keep mask and its survivors' count. */
RSA_HOSTDEVICE void rsa_keep_voxel(const Params *p, const Voxel *voxels, uint32_t index,
                                   uint32_t split_begin, uint32_t split_end,
                                   const Figure *figures, const uint32_t *cell_counts,
                                   const uint32_t *cell_entries, uint32_t cover_depth,
                                   uint8_t *keep, uint32_t *kept)
{
    uint32_t mask = rsa_split_and_reject_voxel(p, voxels, index, split_begin, split_end, figures,
                                               cell_counts, cell_entries, cover_depth);
    keep[index] = (uint8_t)mask;
    kept[index] = rsa_mask_count(mask);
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

/* ---- The device pipeline's decisions on the device (one host wait per iteration) ----
 * Stage C settled: no candidate is left undecided after the rounds the host launched ahead.
 * Until it has, every launch after stage C does nothing; the host, reading the counters at the
 * iteration's end, launches more rounds and then those launches again (src/pipeline/device.rs). */
RSA_HOSTDEVICE int rsa_stage_c_settled(const uint32_t *counters)
{
    return counters[RSA_COUNTER_UNDECIDED] == 0u;
}

/* The iteration's split and cover depth from its accepted count, by the host's table of its rule
 * (pipeline::decide_split, evaluated for every accepted count: src/pipeline/device.rs,
 * SplitTable): the split is asked for when fewer than `split_below` were accepted, and then is
 * [candidate_begin, candidate_end) (empty when the voxel cap refuses it), with the cover depth
 * `cover_asked_placed` or, when nothing was placed, `cover_asked_empty`; else no split and
 * `cover_not_asked`. */
RSA_HOSTDEVICE void rsa_decide_split(uint32_t *counters, uint32_t split_below,
                                     uint32_t candidate_begin, uint32_t candidate_end,
                                     uint32_t cover_asked_placed, uint32_t cover_asked_empty,
                                     uint32_t cover_not_asked)
{
    uint32_t accepted = counters[RSA_COUNTER_ACCEPTED];
    int asked = accepted < split_below;
    counters[RSA_COUNTER_SPLIT_BEGIN] = asked ? candidate_begin : 0u;
    counters[RSA_COUNTER_SPLIT_END] = asked ? candidate_end : 0u;
    counters[RSA_COUNTER_COVER_DEPTH] =
        asked ? (accepted > 0u ? cover_asked_placed : cover_asked_empty) : cover_not_asked;
}

/* After stage E's scan of the survivors' counts (`kept`, voxel_count + 1 of them): how many
 * voxels are left, and how many of them are fine (those before the split's end, or before the
 * old fine ones' end when nothing was split). */
RSA_HOSTDEVICE void rsa_record_kept(const uint32_t *kept, uint32_t voxel_count,
                                    uint32_t fine_voxels, uint32_t *counters)
{
    uint32_t begin = counters[RSA_COUNTER_SPLIT_BEGIN], end = counters[RSA_COUNTER_SPLIT_END];
    uint32_t fine_end = end > begin ? end : (fine_voxels < voxel_count ? fine_voxels : voxel_count);
    counters[RSA_COUNTER_KEPT] = kept[voxel_count];
    counters[RSA_COUNTER_KEPT_FINE] = kept[fine_end];
}

#endif
