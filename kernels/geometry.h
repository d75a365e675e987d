/* Polydisk geometry shared by every stage and by both backends. Everything here uses only
 * IEEE-exact operations (+ - * /, comparisons, floor) with FMA contraction off on both
 * compilers, so the GPU and the host produce bit-identical results; that is why sine and cosine
 * are our own polynomials instead of the (differently rounded) CUDA and libm ones. */
#ifndef POLYRSA_GEOMETRY_H
#define POLYRSA_GEOMETRY_H

#include "rsa.h"

#define RSA_PI 3.14159265358979323846
#define RSA_TWO_PI 6.28318530717958647693

/* sin and cos of `angle` (|angle| < 1e6): Cody-Waite reduction by pi/2 into [-pi/4, pi/4], then
 * Taylor series whose truncation error there is below 1e-19. */
RSA_HOSTDEVICE void rsa_sincos(real angle, real *sine, real *cosine)
{
    const real two_over_pi = 0.63661977236758134308;
    /* pi/2 split so that quadrant * pio2_high is exact for |quadrant| < 2^20 */
    const real pio2_high = 1.57079632673412561417e+00;
    const real pio2_low = 6.07710050650619224932e-11;
    real quadrant_real = floor(angle * two_over_pi + 0.5);
    real r = (angle - quadrant_real * pio2_high) - quadrant_real * pio2_low;
    real r2 = r * r;
    real s = 1.0 / 355687428096000.0;
    s = s * r2 - 1.0 / 1307674368000.0;
    s = s * r2 + 1.0 / 6227020800.0;
    s = s * r2 - 1.0 / 39916800.0;
    s = s * r2 + 1.0 / 362880.0;
    s = s * r2 - 1.0 / 5040.0;
    s = s * r2 + 1.0 / 120.0;
    s = s * r2 - 1.0 / 6.0;
    s = r + r * r2 * s;
    real c = -1.0 / 6402373705728000.0;
    c = c * r2 + 1.0 / 20922789888000.0;
    c = c * r2 - 1.0 / 87178291200.0;
    c = c * r2 + 1.0 / 479001600.0;
    c = c * r2 - 1.0 / 3628800.0;
    c = c * r2 + 1.0 / 40320.0;
    c = c * r2 - 1.0 / 720.0;
    c = c * r2 + 1.0 / 24.0;
    c = 1.0 - 0.5 * r2 + r2 * r2 * c;
    long long quadrant = (long long)quadrant_real;
    switch (((quadrant % 4) + 4) % 4) {
    case 0: *sine = s; *cosine = c; break;
    case 1: *sine = c; *cosine = -s; break;
    case 2: *sine = -s; *cosine = -c; break;
    default: *sine = -c; *cosine = s; break;
    }
}

/* Minimum-image difference along one periodic axis of length `length`, for |delta| < length. */
RSA_HOSTDEVICE real rsa_periodic_delta(real delta, real length)
{
    if (delta > 0.5 * length) return delta - length;
    if (delta < -0.5 * length) return delta + length;
    return delta;
}

/* The neighbour-grid cell holding point (x, y), with 0 <= x < world_x (clamped against rounding). */
RSA_HOSTDEVICE uint32_t rsa_cell_of(const Params *p, real x, real y)
{
    long long cx = (long long)floor(x / p->cell_size);
    long long cy = (long long)floor(y / p->cell_size);
    if (cx < 0) cx = 0;
    if (cy < 0) cy = 0;
    if (cx >= (long long)p->cells_x) cx = p->cells_x - 1;
    if (cy >= (long long)p->cells_y) cy = p->cells_y - 1;
    return (uint32_t)cy * p->cells_x + (uint32_t)cx;
}

/* The k-th (0..8) cell of the 3x3 periodic neighbourhood around `cell`. A world of at least 3x3
 * cells keeps the nine distinct. */
RSA_HOSTDEVICE uint32_t rsa_neighbour_cell(const Params *p, uint32_t cell, int k)
{
    uint32_t cx = cell % p->cells_x;
    uint32_t cy = cell / p->cells_x;
    uint32_t nx = (cx + p->cells_x + (uint32_t)(k % 3) - 1) % p->cells_x;
    uint32_t ny = (cy + p->cells_y + (uint32_t)(k / 3) - 1) % p->cells_y;
    return ny * p->cells_x + nx;
}

/* Does figure b, displaced by (dx, dy) from figure a (minimum image already applied), overlap a?
 * Two polydisks overlap when some disk of one and some disk of the other have centre distance
 * strictly below the sum of their radii. */
RSA_HOSTDEVICE int rsa_overlap_at(const Params *p, real angle_a, real dx, real dy, real angle_b)
{
    real reach = 2.0 * p->enclosing_radius;
    if (dx * dx + dy * dy >= reach * reach) return 0;
    real sa, ca, sb, cb;
    rsa_sincos(angle_a, &sa, &ca);
    rsa_sincos(angle_b, &sb, &cb);
    for (uint32_t i = 0; i < p->disk_count; ++i) {
        real ax = p->disk_x[i] * ca - p->disk_y[i] * sa;
        real ay = p->disk_x[i] * sa + p->disk_y[i] * ca;
        for (uint32_t j = 0; j < p->disk_count; ++j) {
            real bx = dx + p->disk_x[j] * cb - p->disk_y[j] * sb;
            real by = dy + p->disk_x[j] * sb + p->disk_y[j] * cb;
            real ex = bx - ax;
            real ey = by - ay;
            real contact = p->disk_r[i] + p->disk_r[j];
            if (ex * ex + ey * ey < contact * contact) return 1;
        }
    }
    return 0;
}

RSA_HOSTDEVICE int rsa_figures_overlap(const Params *p, const Figure *a, const Figure *b)
{
    real dx = rsa_periodic_delta(b->x - a->x, p->world_x);
    real dy = rsa_periodic_delta(b->y - a->y, p->world_y);
    return rsa_overlap_at(p, a->angle, dx, dy, b->angle);
}

/* Is some angle t0 + 2 pi k inside [low, high]? */
RSA_HOSTDEVICE int rsa_interval_contains(real low, real high, real t0)
{
    real k = ceil((low - t0) / RSA_TWO_PI);
    return t0 + k * RSA_TWO_PI <= high;
}

/* A voxel with its size: the lower corner and the sides in x, y (one side) and angle. */
typedef struct VoxelBox {
    real x, y, angle;
    real side, angle_width;
} VoxelBox;

/* Children of a split: 8 (halved x, y and angle), or 4 when the angle is never split. */
RSA_HOSTDEVICE uint32_t rsa_children(const Params *p) { return p->split_angle ? 8u : 4u; }

/* Voxel `index` of the array: the first p->fine_voxels have the fine size, the rest twice it
 * (in the angle too when splits halve it). */
RSA_HOSTDEVICE VoxelBox rsa_voxel_box(const Params *p, const Voxel *voxels, uint32_t index)
{
    VoxelBox box;
    real scale = index < p->fine_voxels ? 1.0 : 2.0;
    box.x = voxels[index].x;
    box.y = voxels[index].y;
    box.angle = voxels[index].angle;
    box.side = scale * p->voxel_side;
    box.angle_width = (p->split_angle ? scale : 1.0) * p->voxel_angle;
    return box;
}

/* Child k (0 .. rsa_children - 1) of a split: halved in x (bit 0), y (bit 1) and, when splits
 * halve it, angle (bit 2). Children keep their parent's place in the order, so the order (and
 * the random stream) is the same whether a pipeline splits and squashes in two passes or tests
 * the children before writing them. */
RSA_HOSTDEVICE VoxelBox rsa_voxel_child(const Params *p, VoxelBox parent, uint32_t k)
{
    VoxelBox child;
    child.side = 0.5 * parent.side;
    child.angle_width = p->split_angle ? 0.5 * parent.angle_width : parent.angle_width;
    child.x = parent.x + ((k & 1u) ? child.side : 0.0);
    child.y = parent.y + ((k & 2u) ? child.side : 0.0);
    child.angle = parent.angle + ((k & 4u) ? child.angle_width : 0.0);
    return child;
}

/* For every disk of a shape whose centre lies anywhere in `box` (all x, y, angle inside it),
 * the axis-aligned box that holds that disk's centre: the exact interval bounds of cos and sin
 * over the voxel's angle interval (thesis 2.2.4, with its y-term typo corrected). */
typedef struct DiskRange {
    real x_low, x_high, y_low, y_high;
} DiskRange;

RSA_HOSTDEVICE DiskRange rsa_disk_range(const Params *p, const VoxelBox *box, uint32_t disk)
{
    real low = box->angle + p->disk_direction[disk];
    real high = low + box->angle_width;
    real s_low, c_low, s_high, c_high;
    rsa_sincos(low, &s_low, &c_low);
    rsa_sincos(high, &s_high, &c_high);
    real cos_max = rsa_interval_contains(low, high, 0.0) ? 1.0 : (c_low > c_high ? c_low : c_high);
    real cos_min = rsa_interval_contains(low, high, RSA_PI) ? -1.0 : (c_low < c_high ? c_low : c_high);
    real sin_max = rsa_interval_contains(low, high, 0.5 * RSA_PI) ? 1.0 : (s_low > s_high ? s_low : s_high);
    real sin_min = rsa_interval_contains(low, high, -0.5 * RSA_PI) ? -1.0 : (s_low < s_high ? s_low : s_high);
    real d = p->disk_distance[disk];
    DiskRange range;
    range.x_low = box->x + d * cos_min;
    range.x_high = box->x + box->side + d * cos_max;
    range.y_low = box->y + d * sin_min;
    range.y_high = box->y + box->side + d * sin_max;
    return range;
}

/* Which virtual disks can take part in blocking a voxel: the farthest point of a disk's range
 * box from any point is at least the box's half-diagonal, so a disk whose half-diagonal reaches
 * r_i + r_max can block nothing. Early, large voxels have none, and skip the neighbour scan. */
RSA_HOSTDEVICE uint32_t rsa_usable_disks(const Params *p, const DiskRange *ranges, uint32_t *usable)
{
    real r_max = 0.0;
    for (uint32_t j = 0; j < p->disk_count; ++j) r_max = p->disk_r[j] > r_max ? p->disk_r[j] : r_max;
    uint32_t count = 0;
    for (uint32_t i = 0; i < p->disk_count; ++i) {
        real half_x = 0.5 * (ranges[i].x_high - ranges[i].x_low);
        real half_y = 0.5 * (ranges[i].y_high - ranges[i].y_low);
        real reach = p->disk_r[i] + r_max;
        if (half_x * half_x + half_y * half_y < reach * reach) usable[count++] = i;
    }
    return count;
}

/* Does the placed figure, at (fx, fy) relative to the voxel's own frame (minimum image applied,
 * voxel corner at its true coordinates), overlap every shape that could be placed in the voxel?
 * True when, for some disk i of the virtual shape and disk j of the figure, the largest distance
 * between their centres over the whole voxel is below r_i + r_j. Only the `usable` virtual disks
 * (rsa_usable_disks) are tried. */
RSA_HOSTDEVICE int rsa_voxel_blocked_at(const Params *p, const DiskRange *ranges,
                                        const uint32_t *usable, uint32_t usable_count, real fx,
                                        real fy, real fangle)
{
    /* A pair (i, j) can only block when disk j's centre is within r_i + r_j of the centre of
     * disk i's range box; disk j lies within R - r_j of the figure's centre, so only virtual
     * disks whose box centre is within R + r_i of the figure's centre can take part. */
    uint32_t near[RSA_MAX_DISKS];
    uint32_t near_count = 0;
    for (uint32_t u = 0; u < usable_count; ++u) {
        uint32_t i = usable[u];
        real cx = 0.5 * (ranges[i].x_low + ranges[i].x_high) - fx;
        real cy = 0.5 * (ranges[i].y_low + ranges[i].y_high) - fy;
        real reach = p->enclosing_radius + p->disk_r[i];
        if (cx * cx + cy * cy < reach * reach) near[near_count++] = i;
    }
    if (near_count == 0) return 0;
    real sf, cf;
    rsa_sincos(fangle, &sf, &cf);
    for (uint32_t j = 0; j < p->disk_count; ++j) {
        real px = fx + p->disk_x[j] * cf - p->disk_y[j] * sf;
        real py = fy + p->disk_x[j] * sf + p->disk_y[j] * cf;
        for (uint32_t u = 0; u < near_count; ++u) {
            uint32_t i = near[u];
            real ax = px - ranges[i].x_low;
            real bx = ranges[i].x_high - px;
            real ay = py - ranges[i].y_low;
            real by = ranges[i].y_high - py;
            real far_x = ax > bx ? ax : bx;
            real far_y = ay > by ? ay : by;
            real contact = p->disk_r[i] + p->disk_r[j];
            if (far_x * far_x + far_y * far_y < contact * contact) return 1;
        }
    }
    return 0;
}

/* Where a figure sits in the voxel's frame: the minimum image of its centre relative to the
 * voxel's centre, shifted back to absolute coordinates around the voxel. Returns 0 when the
 * figure is too far to block the voxel (the virtual shape at the voxel's centre must overlap it,
 * so the centres are closer than 2R). */
RSA_HOSTDEVICE int rsa_figure_near_voxel(const Params *p, const VoxelBox *box, const Figure *figure,
                                         real *fx, real *fy)
{
    real centre_x = box->x + 0.5 * box->side;
    real centre_y = box->y + 0.5 * box->side;
    real dx = rsa_periodic_delta(figure->x - centre_x, p->world_x);
    real dy = rsa_periodic_delta(figure->y - centre_y, p->world_y);
    real reach = 2.0 * p->enclosing_radius;
    if (dx * dx + dy * dy >= reach * reach) return 0;
    *fx = centre_x + dx;
    *fy = centre_y + dy;
    return 1;
}

#endif
